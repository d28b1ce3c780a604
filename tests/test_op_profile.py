"""benchmarks/op_profile.py's reading of a trace and of the dumped HLO: each op's time and
calls from ``jax.profiler``'s trace of a small program, and its source from ``op_name``."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import pytest

import benchmark_module

# A benchmark's module (its `import _common` configures the process): in the slow part.
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def op_profile():
    return benchmark_module.load("op_profile")


def test_a_traced_program_s_ops_are_counted_per_call(op_profile, tmp_path):
    step = jax.jit(lambda x: jnp.tanh(x @ x) + 1.0)
    x = jnp.ones((64, 64))
    step(x).block_until_ready()
    jax.profiler.start_trace(str(tmp_path))
    for _ in range(3):
        x = step(x).block_until_ready()
    jax.profiler.stop_trace()
    total, calls = op_profile.op_times(tmp_path)
    assert total and sum(total.values()) > 0
    assert all(calls[op] % 3 == 0 for op in calls)  # every op of the program ran 3 times
    assert not any(op.startswith(op_profile.NOT_OPS) for op in total)


def test_each_op_is_named_for_its_source(op_profile, tmp_path):
    (tmp_path / "module_0001.jit_run.cpu_after_optimizations.txt").write_text(
        "  %add_bitcast_fusion.9 = f32[1600,306]{1,0} fusion(%p), kind=kLoop, "
        'metadata={op_name="jit(run_groups)/while/body/closed_call/vmap()/QNetwork._dense/'
        'NoisyDense_1/add" stack_frame_id=1}\n'
        "  ROOT %copy.3 = f32[4]{0} copy(%q)\n"
    )
    names = op_profile.source_names(tmp_path)
    assert names == {
        "add_bitcast_fusion.9": "jit(run_groups)/while/body/closed_call/vmap()/"
        "QNetwork._dense/NoisyDense_1/add"
    }
    assert op_profile.short(names["add_bitcast_fusion.9"]) == "QNetwork._dense/NoisyDense_1/add"


def test_a_fusions_size_is_the_instructions_it_computes_per_element(op_profile, tmp_path):
    (tmp_path / "module_0002.jit_run.cpu_after_optimizations.txt").write_text(
        "%fused_computation.7 (param_0.1: f32[1600], param_1.2: f32[306]) -> f32[1600,306] {\n"
        "  %param_0.1 = f32[1600]{0} parameter(0)\n"
        "  %param_1.2 = f32[306]{0} parameter(1)\n"
        "  %constant.3 = f32[] constant(2)\n"
        "  %broadcast.4 = f32[1600,306]{1,0} broadcast(%param_0.1), dimensions={0}\n"
        "  %broadcast.5 = f32[1600,306]{1,0} broadcast(%param_1.2), dimensions={1}\n"
        "  ROOT %multiply.6 = f32[1600,306]{1,0} multiply(%broadcast.4, %broadcast.5)\n"
        "}\n\n"
        "ENTRY %main.9 (p: f32[1600], q: f32[306]) -> f32[1600,306] {\n"
        "  %p = f32[1600]{0} parameter(0)\n"
        "  %q = f32[306]{0} parameter(1)\n"
        "  ROOT %multiply_fusion.2 = f32[1600,306]{1,0} fusion(%p, %q), kind=kLoop, "
        "calls=%fused_computation.7\n"
        "}\n"
    )
    assert op_profile.fused_sizes(tmp_path) == {"multiply_fusion.2": 3}
