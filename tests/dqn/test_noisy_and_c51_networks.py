"""Noisy layers draw their noise from the key of the call, once for the whole batch; C51's
network returns Q = Σ p z unless asked for its logits."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from jaxdqn.dqn.networks import QNetwork

NOISY = QNetwork(num_actions=3, net_arch=(8,), noisy=True, dueling=True, num_atoms=5)
OBS = jax.random.normal(jax.random.key(0), (6, 4))


def apply(obs, key=None, **kwargs):
    rngs = {} if key is None else {"rngs": {"noise": key}}
    return NOISY.apply(PARAMS, obs, **rngs, **kwargs)


PARAMS = NOISY.init(jax.random.key(1), OBS[:1])


def test_noise_changes_with_the_key_and_not_with_the_batch():
    key = jax.random.key(7)
    whole = apply(OBS, key)
    np.testing.assert_allclose(apply(OBS[2:3], key)[0], whole[2], rtol=1e-6, atol=1e-7)
    assert not np.allclose(apply(OBS, jax.random.key(8)), whole)
    np.testing.assert_array_equal(apply(OBS, key), whole)


def test_without_a_key_the_network_is_its_mean():
    mean = apply(OBS)
    np.testing.assert_array_equal(apply(OBS), mean)
    assert not np.allclose(apply(OBS, jax.random.key(7)), mean)


def test_categorical_q_is_the_expectation_of_the_logits():
    logits = apply(OBS, return_logits=True)
    assert logits.shape == (6, 3, 5)
    z = jnp.linspace(-10.0, 10.0, 5)
    np.testing.assert_allclose(
        apply(OBS), (jax.nn.softmax(logits, -1) * z).sum(-1), rtol=1e-5, atol=1e-6
    )


def test_the_noisy_layer_is_the_papers_kernel_formed_or_not():
    """``NoisyDense`` is ``x(μ + σ ⊙ f(p)f(q)ᵀ) + μ_b + σ_b ⊙ f(q)``: on a few rows (acting)
    a product that never forms the kernel, on a batch the kernel formed; both the same
    numbers, to float32 rounding, as the formula."""
    from jaxdqn.dqn.networks import FACTORISED_ROWS, NoisyDense

    layer = NoisyDense(7, sigma0=0.5)
    params = layer.init(jax.random.key(3), jnp.zeros((1, 11)))["params"]
    params = {**params, "kernel_sigma": params["kernel_sigma"] * 40}  # noise well above μ
    rngs = {"noise": jax.random.key(4)}

    def f(u):
        return jnp.sign(u) * jnp.sqrt(jnp.abs(u))

    for rows in (1, FACTORISED_ROWS, FACTORISED_ROWS + 1, 32):
        x = jax.random.normal(jax.random.key(rows), (rows, 11))
        got = layer.apply({"params": params}, x, rngs=rngs)
        # The key the layer draws p and q from: the first key of its "noise" rng.
        drawn = layer.apply(
            {"params": params}, x, rngs=rngs, method=lambda m, x: m.make_rng("noise")
        )
        key_in, key_out = jax.random.split(drawn)
        p, q = f(jax.random.normal(key_in, (11,))), f(jax.random.normal(key_out, (7,)))
        kernel = params["kernel_mu"] + params["kernel_sigma"] * jnp.outer(p, q)
        expected = x @ kernel + params["bias_mu"] + params["bias_sigma"] * q
        np.testing.assert_allclose(got, expected, rtol=2e-5, atol=2e-6, err_msg=f"{rows} rows")
        assert not np.allclose(got, x @ params["kernel_mu"] + params["bias_mu"], atol=1e-3)


def test_noise_drawn_ahead_and_given_back_is_the_layers_own():
    """``draw_noise`` returns what each noisy layer draws from the rng (every layer's, the
    dueling heads' included); given back as the ``"noise"`` collection, the call is the
    call that drew it, bit for bit, on any batch of the same network."""
    from jaxdqn.dqn.networks import draw_noise

    key = jax.random.key(7)
    drawn = draw_noise(NOISY, PARAMS, OBS[:1], {"noise": key})
    assert set(drawn) == {n for n in PARAMS["params"] if n.startswith("NoisyDense")}
    assert drawn["NoisyDense_0"]["noise_in"].shape == (4,)
    given = {**PARAMS, "noise": drawn}
    for kwargs in ({}, {"return_logits": True}):
        np.testing.assert_array_equal(NOISY.apply(given, OBS, **kwargs), apply(OBS, key, **kwargs))
    other = draw_noise(NOISY, PARAMS, OBS[:1], {"noise": jax.random.key(8)})
    assert not np.allclose(NOISY.apply({**PARAMS, "noise": other}, OBS), apply(OBS, key))
