"""Tests of ``Reach-v0`` / ``ReachImage-v0`` (``jaxdqn.envs.reach``).

Compilations are kept few: every environment variant is built once per module with one
jitted ``step`` (and ``get_obs``), and every test feeds them parameters of the same dtypes
(``canonical``), so changing a parameter's value never recompiles.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from jaxdqn.envs import make
from jaxdqn.envs.reach import (
    REWARD_FUNCTIONS,
    Reach,
    ReachParams,
    ReachState,
    forward_kinematics,
)

RESOLUTION = 72  # the default angle_resolution: 5° per grid step
INCREMENTS = (-4, -1, 0, 1, 4)  # the default increments


def canonical(params: ReachParams) -> ReachParams:
    """The same leaves as strongly typed arrays, so jitted functions see one signature."""
    return jax.tree.map(lambda x: jnp.asarray(np.asarray(x)), params)


class Variant(NamedTuple):
    env: Reach
    params: ReachParams
    step: Any  # jax.jit(env.step)
    get_obs: Any  # jax.jit(env.get_obs)
    reset: Any  # jax.jit(env.reset)
    reset_batch: Any  # jax.jit(jax.vmap(env.reset)), batched parameters too
    step_batch: Any  # jax.jit(jax.vmap(env.step))

    def with_params(self, **changes: Any) -> ReachParams:
        return canonical(self.params.replace(**changes))


def _variant(env_id: str, **overrides: Any) -> Variant:
    env, params = make(env_id, **overrides)
    # jit compiles on first use: a test that needs none of these pays for none.
    return Variant(
        env,
        canonical(params),
        step=jax.jit(env.step),
        get_obs=jax.jit(env.get_obs),
        reset=jax.jit(env.reset),
        reset_batch=jax.jit(jax.vmap(env.reset)),
        step_batch=jax.jit(jax.vmap(env.step)),
    )


#: forward_kinematics jitted once per shape: eager calls would compile each op separately.
fk = jax.jit(forward_kinematics)


def inside(space: Any, x: Any) -> bool:
    """``space.contains`` in numpy, plus shape and dtype (no compilations)."""
    x = np.asarray(x)
    return (
        x.shape == space.shape
        and x.dtype == space.dtype
        and bool(np.all(x >= space.low) and np.all(x <= space.high))
    )


def numpy_fk(angles: Any, lengths: Any) -> np.ndarray:
    """Forward kinematics in float64 numpy: the reference the environment is checked by."""
    absolute = np.cumsum(np.asarray(angles, np.float64))
    steps = np.asarray(lengths, np.float64)[:, None] * np.stack(
        [np.cos(absolute), np.sin(absolute)], -1
    )
    return np.concatenate([np.zeros((1, 2)), np.cumsum(steps, 0)])


@pytest.fixture(scope="module")
def vec() -> Variant:
    return _variant("Reach-v0")


@pytest.fixture(scope="module")
def vec3() -> Variant:
    return _variant("Reach-v0", num_joints=3)


@pytest.fixture(scope="module")
def img() -> Variant:
    return _variant("ReachImage-v0")


@pytest.fixture(params=["vec", "vec3"])
def vector_variant(request) -> Variant:
    return request.getfixturevalue(request.param)


def make_state(
    params: ReachParams,
    joints: Any,
    *,
    target: Any = None,
    target_joints: Any = None,
    time: int = 0,
) -> ReachState:
    """A hand-made state; the end point (and the target, from ``target_joints``) by FK."""
    joints = np.asarray(joints, np.int32)
    end_point = numpy_fk(2 * np.pi * joints / RESOLUTION, params.link_lengths)[-1]
    if target_joints is None:
        target_joints = np.zeros_like(joints)
    else:
        target_joints = np.asarray(target_joints, np.int32)
    if target is None:
        target = numpy_fk(2 * np.pi * target_joints / RESOLUTION, params.link_lengths)[-1]
    return ReachState(
        time=jnp.int32(time),
        joints=jnp.asarray(joints),
        target_joints=jnp.asarray(target_joints),
        target=jnp.asarray(target, jnp.float32),
        end_point=jnp.asarray(end_point, jnp.float32),
    )


def world_to_pixel(xy: Any, reach: float, size: int) -> np.ndarray:
    """The documented mapping: world (x, y) -> image (col, row), +y up, margin 1.1."""
    xy = np.asarray(xy, np.float64)
    extent = 1.1 * reach
    col = (xy[..., 0] + extent) / (2 * extent) * size - 0.5
    row = (extent - xy[..., 1]) / (2 * extent) * size - 0.5
    return np.stack([col, row], axis=-1)


# --------------------------------------------------------------------------- kinematics


def test_forward_kinematics_by_hand():
    half = np.array([0.5, 0.5], np.float32)
    np.testing.assert_allclose(
        fk(jnp.array([0.0, math.pi / 2]), half),
        [[0, 0], [0.5, 0], [0.5, 0.5]],
        atol=1e-6,
    )
    # Joint angles are relative: the second link turns another 90° from the first.
    np.testing.assert_allclose(
        fk(jnp.array([math.pi / 2, math.pi / 2]), half),
        [[0, 0], [0, 0.5], [-0.5, 0.5]],
        atol=1e-6,
    )
    np.testing.assert_allclose(
        fk(jnp.array([0.0, math.pi, math.pi]), jnp.array([1.0, 2.0, 3.0])),
        [[0, 0], [1, 0], [-1, 0], [2, 0]],
        atol=1e-5,
    )
    np.testing.assert_allclose(
        fk(jnp.array([math.pi / 4]), jnp.array([2.0])),
        [[0, 0], [math.sqrt(2), math.sqrt(2)]],
        atol=1e-6,
    )


def test_grid_angles_and_defaults(vec, vec3):
    np.testing.assert_allclose(vec.env.joint_angles(np.array([0, 18, 36])), [0, np.pi / 2, np.pi])
    assert REWARD_FUNCTIONS == ("negative_distance", "distance_improvement", "sparse")
    assert vec.env.num_actions == 10 and vec3.env.num_actions == 15
    assert vec.env.increments == INCREMENTS and vec.env.angle_resolution == RESOLUTION
    np.testing.assert_allclose(vec.params.link_lengths, [0.5, 0.5])
    np.testing.assert_allclose(vec3.params.link_lengths, [1 / 3] * 3, rtol=1e-6)
    assert int(vec.params.max_steps_in_episode) == 30
    assert vec.env.observation_space().shape == (8,)
    assert vec3.env.observation_space().shape == (10,)


def _check_consistent(variant: Variant, obs: jax.Array, state: ReachState, params) -> None:
    """End point, target and observation agree with forward_kinematics."""
    n = variant.env.num_joints
    reach = float(np.sum(params.link_lengths))
    # Positions are float32 sums of link vectors: a few ulp of the reach (hypothesis found
    # 2.3e-6 at a reach of 5, about 5 ulp).
    position_atol = 2e-6 * max(1.0, reach)
    angles = 2 * np.pi * np.asarray(state.joints) / RESOLUTION
    arm = fk(angles, params.link_lengths)
    assert arm.shape == (n + 1, 2)
    np.testing.assert_allclose(state.end_point, arm[-1], atol=position_atol)
    target_arm = fk(2 * np.pi * np.asarray(state.target_joints) / RESOLUTION, params.link_lengths)
    np.testing.assert_allclose(state.target, target_arm[-1], atol=position_atol)
    obs = np.asarray(obs)
    assert obs.shape == (2 * n + 4,) and obs.dtype == np.float32
    np.testing.assert_allclose(obs[:n], np.cos(angles), atol=1e-6)
    np.testing.assert_allclose(obs[n : 2 * n], np.sin(angles), atol=1e-6)
    np.testing.assert_allclose(
        obs[2 * n : 2 * n + 2], np.asarray(target_arm[-1]) / reach, atol=2e-6
    )
    np.testing.assert_allclose(obs[2 * n + 2 :], np.asarray(arm[-1]) / reach, atol=2e-6)
    assert inside(variant.env.observation_space(), obs)


def test_end_point_and_observation_follow_forward_kinematics(vector_variant):
    variant = vector_variant
    # Unequal links catch a swapped link order.
    lengths = np.linspace(0.2, 0.6, variant.env.num_joints).astype(np.float32)
    params = variant.with_params(link_lengths=lengths)
    obs, state = variant.reset(jax.random.key(0), params)
    _check_consistent(variant, obs, state, params)
    key = jax.random.key(1)
    for t in range(12):
        key, key_step = jax.random.split(key)
        action = (7 * t + 3) % variant.env.num_actions
        obs, state, *_ = variant.step(key_step, state, action, params)
        _check_consistent(variant, obs, state, params)


def test_each_action_moves_its_joint_by_its_increment(vector_variant):
    variant = vector_variant
    n = variant.env.num_joints
    joints = np.array([70, 2, 35][:n], np.int32)  # near both ends of the grid: wrap-around
    state = make_state(variant.params, joints, target_joints=[9] * n)
    for action in range(variant.env.num_actions):
        _, next_state, *_ = variant.step(jax.random.key(action), state, action, variant.params)
        expected = joints.copy()
        joint, increment = divmod(action, len(INCREMENTS))
        expected[joint] = (expected[joint] + INCREMENTS[increment]) % RESOLUTION
        np.testing.assert_array_equal(next_state.joints, expected, err_msg=f"action {action}")
        assert int(next_state.time) == 1
        np.testing.assert_array_equal(next_state.target_joints, [9] * n)
    # The wrap itself, spelled out: joint 0 at 70 plus 4 is 2; joint 1 at 2 minus 4 is 70.
    _, s, *_ = variant.step(jax.random.key(0), state, 4, variant.params)
    assert int(s.joints[0]) == 2
    _, s, *_ = variant.step(jax.random.key(0), state, len(INCREMENTS), variant.params)
    assert int(s.joints[1]) == 70


# --------------------------------------------------------------------------- rewards


def _transition(vec: Variant, joints, target, action, **param_changes):
    params = vec.with_params(**param_changes)
    state = make_state(params, joints, target=target)
    return state, vec.step(jax.random.key(0), state, action, params)


def _end_point(joints) -> np.ndarray:
    absolute = np.cumsum(2 * np.pi * np.asarray(joints) / RESOLUTION)
    return np.array([np.sum(0.5 * np.cos(absolute)), np.sum(0.5 * np.sin(absolute))])


def test_reward_functions_on_hand_made_transitions(vec):
    target = np.array([0.9, 0.2])
    before = np.array([1.0, 0.0])  # joints (0, 0): stretched along +x
    # Action 3 = joint 0, increment +1: the arm turns 5° towards the target.
    after = np.array([math.cos(math.radians(5)), math.sin(math.radians(5))])
    np.testing.assert_allclose(after, _end_point([1, 0]))
    d_before, d_after = np.linalg.norm(before - target), np.linalg.norm(after - target)
    assert d_after < d_before
    expected = {
        "negative_distance": -d_after,
        "distance_improvement": d_before - d_after,
        "sparse": 0.0,  # d_after ≈ 0.148 > 0.1
    }
    for index, name in enumerate(REWARD_FUNCTIONS):
        for selector in (index, name):
            _, (_, state, reward, terminated, truncated, info) = _transition(
                vec, [0, 0], target, 3, reward_fn=selector
            )
            np.testing.assert_allclose(float(reward), expected[name], atol=1e-6, err_msg=name)
            np.testing.assert_allclose(float(info["distance"]), d_after, atol=1e-6)
            assert not bool(terminated) and not bool(truncated)
            np.testing.assert_array_equal(state.joints, [1, 0])
    # A move away from the target (joint 0 by -4) is a negative improvement.
    away = _end_point([RESOLUTION - 4, 0])
    _, (_, _, reward, *_) = _transition(vec, [0, 0], target, 0, reward_fn=1)
    np.testing.assert_allclose(float(reward), d_before - np.linalg.norm(away - target), atol=1e-6)
    assert float(reward) < 0
    # Holding still (joint 1, increment 0) improves nothing and keeps paying -distance.
    _, (_, _, reward, *_) = _transition(vec, [0, 0], target, 7, reward_fn=1)
    assert abs(float(reward)) < 1e-6
    _, (_, _, reward, *_) = _transition(vec, [0, 0], target, 7, reward_fn=0)
    np.testing.assert_allclose(float(reward), -d_before, atol=1e-6)


def test_sparse_reward_and_termination_on_success(vec):
    target = _end_point([1, 0]) + np.array([0.0, 0.08])  # 0.08 from where action 3 leads
    for terminate in (False, True):
        _, (obs, state, reward, terminated, truncated, info) = _transition(
            vec, [0, 0], target, 3, reward_fn="sparse", terminate_on_success=terminate
        )
        assert float(reward) == 1.0
        assert bool(info["success"])
        assert bool(terminated) == terminate and not bool(truncated)
        # Terminated episodes reset at once; the reached observation is kept for the learner.
        assert int(state.time) == (0 if terminate else 1)
        final = np.asarray(info["final_observation"])
        np.testing.assert_allclose(final[6:], _end_point([1, 0]), atol=1e-6)
        if not terminate:
            np.testing.assert_array_equal(obs, final)
    # Outside the radius: no reward, no termination.
    _, (_, _, reward, terminated, *_) = _transition(
        vec, [0, 0], target, 3, reward_fn="sparse", terminate_on_success=True, success_radius=0.07
    )
    assert float(reward) == 0.0 and not bool(terminated)


# --------------------------------------------------------------------------- episodes


def test_truncation_after_30_steps_resets_to_a_new_target(vec):
    params = vec.params
    obs, state = vec.reset(jax.random.key(0), params)
    space = vec.env.observation_space()
    targets, first_joints = [np.asarray(state.target)], [np.asarray(state.joints)]
    key = jax.random.key(1)
    for t in range(90):
        key, key_step = jax.random.split(key)
        previous_target = np.asarray(state.target)
        obs, state, _, terminated, truncated, info = vec.step(
            key_step, state, t % vec.env.num_actions, params
        )
        assert inside(space, obs)
        assert not bool(terminated)
        episode_over = (t + 1) % 30 == 0
        assert bool(truncated) == episode_over, f"step {t + 1}"
        assert int(state.time) == (t + 1) % 30
        if episode_over:
            # The final observation still shows the old target; the new one a fresh draw.
            np.testing.assert_allclose(info["final_observation"][4:6], previous_target, atol=1e-6)
            np.testing.assert_allclose(obs[4:6], state.target, atol=1e-6)
            targets.append(np.asarray(state.target))
            first_joints.append(np.asarray(state.joints))
        else:
            np.testing.assert_array_equal(state.target, previous_target)
    assert len(targets) == 4
    for i in range(3):
        assert np.linalg.norm(targets[i + 1] - targets[i]) > 1e-3, "target not redrawn"
        assert not np.array_equal(first_joints[i + 1], first_joints[i])


def test_initial_joints_random_or_fixed(vec):
    params = vec.with_params(random_initial_joints=False, initial_joints=[5, 10])
    draws = [vec.reset(jax.random.key(k), params)[1] for k in range(3)]
    for state in draws:
        np.testing.assert_array_equal(state.joints, [5, 10])
    assert len({tuple(np.asarray(s.target_joints)) for s in draws}) == 3
    # 258 default resets, through the batch of 6 that the vmap test compiles anyway.
    batch = jax.tree.map(lambda x: np.stack([np.asarray(x)] * 6), vec.params)
    draws = [vec.reset_batch(jax.random.split(jax.random.key(k), 6), batch)[1] for k in range(43)]
    joints = np.concatenate([np.asarray(s.joints) for s in draws])
    target_joints = np.concatenate([np.asarray(s.target_joints) for s in draws])
    targets = np.concatenate([np.asarray(s.target) for s in draws])
    for drawn in (joints, target_joints):
        assert drawn.min() >= 0 and drawn.max() < RESOLUTION
        assert len(np.unique(drawn)) > 60  # spread over the grid
    # Start and target are drawn independently.
    assert np.mean(np.all(joints == target_joints, axis=-1)) < 0.05
    assert np.linalg.norm(targets, axis=-1).max() <= 1.0 + 1e-6


# --------------------------------------------------------------------------- observations

joint_lists = st.lists(st.integers(0, RESOLUTION - 1), min_size=2, max_size=2)
link_pairs = st.lists(st.floats(0.0625, 4.0, width=32), min_size=2, max_size=2)


@settings(max_examples=40, deadline=None)
@given(joints=joint_lists, target_joints=joint_lists, lengths=link_pairs)
@example(joints=[0, 0], target_joints=[58, 61], lengths=[1.0, 4.0])  # 5 ulp at reach 5
def test_vector_observation_inside_space(vec, joints, target_joints, lengths):
    params = vec.with_params(link_lengths=np.asarray(lengths, np.float32))
    state = make_state(params, joints, target_joints=target_joints)
    obs = vec.get_obs(state, params)
    assert inside(vec.env.observation_space(params), obs)
    _check_consistent(vec, obs, state, params)


def test_image_observation_by_hand(img):
    space = img.env.observation_space()
    assert space.shape == (32, 32, 2) and space.dtype == np.uint8
    assert int(space.low.min()) == 0 and int(space.high.max()) == 255
    # Arm stretched along +x; target up and to the left at (-0.55, 0.55).
    state = make_state(img.params, [0, 0], target=[-0.55, 0.55])
    image = np.asarray(img.get_obs(state, img.params))
    assert image.shape == (32, 32, 2) and image.dtype == np.uint8
    arm, target = image[..., 0], image[..., 1]
    # y = 0 is between rows 15 and 16; x in [0, 1] spans columns 15.5 .. 30.05.
    assert np.all(arm[15:17, 16:30] > 150)
    assert np.all(arm[:14] == 0) and np.all(arm[18:] == 0) and np.all(arm[:, :14] == 0)
    # The target's centre is at pixel (7.5, 7.5): its four neighbours are fully lit.
    assert np.all(target[7:9, 7:9] == 255)
    assert target[7, 7] > 0 and target[20:, :].max() == 0 and target[:, 16:].max() == 0
    assert np.all(arm[7:9, 7:9] == 0)  # channels are separate
    # Straight up (joint 0 at 90°): +y is up, so the arm lies in columns 15-16, rows 1-15.
    state = make_state(img.params, [18, 0], target=[-0.55, 0.55])
    arm = np.asarray(img.get_obs(state, img.params))[..., 0]
    assert np.all(arm[2:15, 15:17] > 150)
    assert np.all(arm[17:] == 0) and np.all(arm[:, :14] == 0) and np.all(arm[:, 18:] == 0)


def _reference_distances(joints, target, lengths, size):
    """Pixel distances (in pixels) to the arm's links and to the target, in numpy."""
    absolute = np.cumsum(2 * np.pi * np.asarray(joints) / RESOLUTION)
    steps = np.asarray(lengths, np.float64)[:, None] * np.stack(
        [np.cos(absolute), np.sin(absolute)], -1
    )
    vertices = world_to_pixel(np.concatenate([[[0, 0]], np.cumsum(steps, 0)]), sum(lengths), size)
    rows, cols = np.mgrid[0:size, 0:size].astype(np.float64)
    pixels = np.stack([cols, rows], -1)[:, :, None, :]
    a, b = vertices[:-1], vertices[1:]
    t = np.clip(np.sum((pixels - a) * (b - a), -1) / np.sum((b - a) ** 2, -1), 0, 1)
    link = np.min(np.linalg.norm(pixels - (a + t[..., None] * (b - a)), axis=-1), -1)
    centre = world_to_pixel(target, sum(lengths), size)
    return link, np.linalg.norm(pixels[:, :, 0] - centre, axis=-1), vertices, centre


@settings(max_examples=30, deadline=None)
@given(joints=joint_lists, target_joints=joint_lists, lengths=link_pairs)
def test_image_observation_draws_links_and_target(img, joints, target_joints, lengths):
    params = img.with_params(link_lengths=np.asarray(lengths, np.float32))
    state = make_state(params, joints, target_joints=target_joints)
    image = np.asarray(img.get_obs(state, params))
    assert image.shape == (32, 32, 2) and image.dtype == np.uint8
    assert inside(img.env.observation_space(), image)
    link, target, vertices, centre = _reference_distances(
        joints, np.asarray(state.target), lengths, 32
    )
    for channel, distance, radius in ((0, link, 0.75), (1, target, 1.5)):
        lit = image[..., channel] > 0
        assert np.all(lit[distance < radius + 0.45]), f"channel {channel}: a pixel is missing"
        assert not np.any(lit[distance > radius + 0.55]), f"channel {channel}: a stray pixel"
    # The pixel nearest the target's centre is fully lit; pixels along each link are lit.
    col, row = np.clip(np.round(centre).astype(int), 0, 31)
    assert image[row, col, 1] == 255
    for fraction in np.linspace(0.05, 0.95, 7):
        points = vertices[:-1] + fraction * (vertices[1:] - vertices[:-1])
        for col, row in np.clip(np.round(points).astype(int), 0, 31):
            assert image[row, col, 0] > 0


def test_image_size_is_a_static_option():
    env, params = make("ReachImage-v0", image_size=16)
    obs, _ = jax.eval_shape(env.reset, jax.random.key(0), params)
    assert obs.shape == (16, 16, 2) == env.observation_space().shape
    assert obs.dtype == np.uint8


def test_render(vec):
    state = make_state(vec.params, [0, 0], target=[-0.55, 0.55])
    frame = np.asarray(jax.jit(vec.env.render)(state, vec.params))
    assert frame.shape == (128, 128, 3) and frame.dtype == np.uint8
    np.testing.assert_array_equal(frame[0, 0], [255, 255, 255])  # background
    np.testing.assert_array_equal(frame[32, 32], [220, 40, 40])  # target, centre (31.5, 31.5)
    np.testing.assert_array_equal(frame[64, 122], [255, 150, 0])  # end point (121.7, 63.5)
    np.testing.assert_array_equal(frame[64, 64], [60, 60, 60])  # base joint (63.5, 63.5)
    np.testing.assert_array_equal(frame[64, 80], [40, 80, 200])  # a link
    # The success circle (radius 0.1 = 5.8 px) around the target is green.
    ring = frame[32, 37]
    assert ring[1] > ring[0] and ring[1] > ring[2]


# --------------------------------------------------------------------------- vmap


def _batched_params(env: Reach, params: ReachParams, batch: int) -> ReachParams:
    rng = np.random.default_rng(0)
    n = env.num_joints
    return canonical(
        params.replace(
            link_lengths=rng.uniform(0.2, 1.0, (batch, n)).astype(np.float32),
            reward_fn=np.arange(batch, dtype=np.int32) % len(REWARD_FUNCTIONS),
            success_radius=np.array([0.1, 0.1, 0.5, 5.0, 0.1, 5.0], np.float32),
            terminate_on_success=np.array([False, False, True, True, False, True]),
            random_initial_joints=np.array([True, False, True, False, True, True]),
            initial_joints=rng.integers(0, RESOLUTION, (batch, n)).astype(np.int32),
            max_steps_in_episode=np.array([30, 2, 30, 1, 30, 3], np.int32),
        )
    )


def _assert_same(batched: Any, single: Any, i: int, what: str) -> None:
    """Integers and booleans exactly; floats to rounding; uint8 images to one grey level.

    Bit-identical floats across compilation modes are not to be had: inside a jitted fusion
    XLA contracts ``a * b + c`` into one fused multiply-add, which eager op-by-op execution
    does not, so the last bit may differ.
    """
    paths = jax.tree_util.tree_leaves_with_path(batched)
    for (path, b), s in zip(paths, jax.tree.leaves(single), strict=True):
        b, s = np.asarray(b)[i], np.asarray(s)
        where = f"{what}, env {i}, {jax.tree_util.keystr(path)}"
        assert b.shape == s.shape and b.dtype == s.dtype, where
        if b.dtype == np.uint8:
            difference = np.abs(b.astype(int) - s.astype(int))
            assert difference.max() <= 1 and np.mean(difference > 0) < 0.01, where
        elif np.issubdtype(b.dtype, np.floating):
            np.testing.assert_allclose(b, s, rtol=1e-6, atol=2e-6, err_msg=where)
        else:
            np.testing.assert_array_equal(b, s, err_msg=where)


def _row(tree: Any, i: int) -> Any:
    """Environment ``i`` of a batched pytree, sliced in numpy (no compilations)."""
    return jax.tree.map(lambda x: np.asarray(x)[i], tree)


@pytest.mark.parametrize("variant_name", ["vec", "img"])
def test_jit_vmap_equals_per_environment_step(request, variant_name):
    """jit(vmap(reset/step)) over a batch of differing parameters = un-jitted, one by one."""
    variant = request.getfixturevalue(variant_name)
    env, batch = variant.env, 6
    params = _batched_params(env, variant.params, batch)
    one = [_row(params, i) for i in range(batch)]
    reset_keys = jax.random.split(jax.random.key(0), batch)
    obs, state = variant.reset_batch(reset_keys, params)
    for i in range(batch):
        _assert_same((obs, state), env.reset(reset_keys[i], one[i]), i, "reset")
    rng = np.random.default_rng(1)
    for t in range(2):
        actions = rng.integers(0, env.num_actions, batch).astype(np.int32)
        step_keys = jax.random.split(jax.random.key(10 + t), batch)
        out = variant.step_batch(step_keys, state, actions, params)
        for i in range(batch):
            expected = env.step(step_keys[i], _row(state, i), actions[i], one[i])
            _assert_same(out, expected, i, f"step {t}")
        state = out[1]
        terminated, truncated = np.asarray(out[3]), np.asarray(out[4])
        # The batch exercises every path: env 3 terminates, env 1 truncates after 2 steps.
        assert terminated[3] and not terminated[0]
        assert truncated[1] == (t == 1)


# --------------------------------------------------------------------------- validation


@pytest.mark.parametrize(
    ("overrides", "field"),
    [
        ({"link_lengths": [0.5, -0.1]}, "link_lengths"),
        ({"link_lengths": [0.5, 0.0]}, "link_lengths"),
        ({"link_lengths": [0.3, 0.3, 0.4]}, "link_lengths"),
        ({"success_radius": 0.0}, "success_radius"),
        ({"success_radius": -1.0}, "success_radius"),
        ({"reward_fn": 3}, "reward_fn"),
        ({"reward_fn": -1}, "reward_fn"),
        ({"reward_fn": 1.5}, "reward_fn"),
        ({"reward_fn": "shaped"}, "reward_fn"),
        ({"initial_joints": [0, 72]}, "initial_joints"),
        ({"initial_joints": [0]}, "initial_joints"),
        ({"max_steps_in_episode": 0}, "max_steps_in_episode"),
        ({"num_joints": 0}, "num_joints"),
        ({"num_joints": 2.0}, "num_joints"),
        ({"angle_resolution": 2}, "angle_resolution"),
        ({"increments": ()}, "increments"),
        ({"increments": (1.5, -1)}, "increments"),
        ({"increments": "12"}, "increments"),
        ({"increments": (1, 72)}, "increments"),
        ({"increments": (1, 1)}, "increments"),
        ({"image_size": 4}, "image_size"),
        ({"render_size": 8}, "render_size"),
    ],
)
def test_bad_values_raise_naming_the_field(overrides, field):
    with pytest.raises(ValueError, match=field):
        make("Reach-v0", **overrides)


def test_bad_values_name_the_value():
    with pytest.raises(ValueError, match=r"link_lengths.*-0\.1"):
        make("Reach-v0", link_lengths=[0.5, -0.1])
    with pytest.raises(ValueError, match="image_size must be an int >= 8, got 4"):
        make("ReachImage-v0", image_size=4)


def test_reward_fn_accepts_names():
    _, params = make("Reach-v0", reward_fn="distance_improvement")
    assert int(params.reward_fn) == 1
    swept = ReachParams(reward_fn=["sparse", "negative_distance", 1])
    np.testing.assert_array_equal(swept.reward_fn, [2, 0, 1])
    Reach().check_params(swept)  # a batch of valid selectors passes
