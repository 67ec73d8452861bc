"""The exchange order derived from the connection graph."""

from __future__ import annotations

import pytest

from cosim_master.scenario import ConnectionSpec
from cosim_master.step_plan import plan_steps


def con(a: str, b: str) -> ConnectionSpec:
    sc, sv = a.split(".")
    ec, ev = b.split(".")
    return ConnectionSpec(sc, sv, ec, ev)


# The paper's loop: only the scan generator has direct feedthrough (tau -> r).
AFM_DEPS = {
    "adapter": {"eps": (), "tau": ()},
    "scan": {"r_x": ("tau",), "r_y": ("tau",)},
    "xy": {"u_x": (), "u_y": ()},
    "z": {"u_z": ()},
    "plant": {"p_x": (), "p_y": (), "e_z": ()},
}
AFM_CONS = [con("adapter.tau", "scan.tau"), con("adapter.eps", "xy.eps"),
            con("scan.r_x", "xy.r_x"), con("scan.r_y", "xy.r_y"), con("plant.p_x", "xy.p_x"),
            con("xy.u_x", "plant.u_x"), con("plant.e_z", "z.e_z"), con("z.u_z", "plant.u_z"),
            con("plant.e_z", "adapter.e_z")]


def test_afm_loop_reads_state_outputs_first_and_orders_the_scan_generator() -> None:
    plan = plan_steps(list(AFM_DEPS), AFM_DEPS, AFM_CONS)
    assert plan.feedthrough == ("scan",)
    assert set(plan.state_only) == {"adapter", "xy", "z", "plant"}
    assert plan.jacobi_breaks == ()


def test_feedthrough_chain_is_topologically_sorted() -> None:
    deps = {"c": {"y": ("u",)}, "a": {"y": ()}, "b": {"y": ("u",)}}
    cons = [con("a.y", "b.u"), con("b.y", "c.u")]
    plan = plan_steps(["c", "a", "b"], deps, cons)
    assert plan.feedthrough == ("b", "c")
    assert plan.state_only == ("a",)


def test_unknown_dependencies_count_as_feedthrough() -> None:
    deps = {"a": {"y": ()}, "b": {"y": None}}
    plan = plan_steps(["a", "b"], deps, [con("a.y", "b.u")])
    assert plan.feedthrough == ("b",)


def test_algebraic_loop_is_broken_and_reported() -> None:
    deps = {"a": {"y": ("u",)}, "b": {"y": ("u",)}}
    cons = [con("a.y", "b.u"), con("b.y", "a.u")]
    plan = plan_steps(["a", "b"], deps, cons)
    assert len(plan.jacobi_breaks) == 1
    assert set(plan.feedthrough) == {"a", "b"}
    assert "algebraic loop" in plan.describe()


def test_an_input_that_does_not_feed_through_does_not_order() -> None:
    # b's output depends on v only; the connection into u creates no constraint.
    deps = {"a": {"y": ("u",)}, "b": {"y": ("v",)}}
    cons = [con("a.y", "b.u"), con("b.y", "a.u")]
    plan = plan_steps(["a", "b"], deps, cons)
    assert plan.feedthrough == ("a",)
    assert plan.jacobi_breaks == ()


def test_jacobi_mode_reads_everything_first() -> None:
    plan = plan_steps(list(AFM_DEPS), AFM_DEPS, AFM_CONS, mode="jacobi")
    assert plan.feedthrough == ()
    assert set(plan.state_only) == set(AFM_DEPS)


def test_unknown_mode_is_refused() -> None:
    with pytest.raises(ValueError, match="mode must be"):
        plan_steps([], {}, [], mode="newton")


def test_an_input_without_feedthrough_still_orders_its_source_first() -> None:
    # b's output depends on v only, but b also takes w from a: a must be read before b
    # writes its inputs, or b steps with a's previous value of y.
    deps = {"b": {"z": ("v",)}, "a": {"y": ("u",)}, "s": {"x": ()}}
    cons = [con("s.x", "a.u"), con("s.x", "b.v"), con("a.y", "b.w")]
    plan = plan_steps(["b", "a", "s"], deps, cons)
    assert plan.feedthrough == ("a", "b")
    assert plan.rewrite == () and plan.jacobi_breaks == ()


def test_a_cycle_through_an_input_without_feedthrough_rewrites_instead_of_breaking() -> None:
    # a.y -> b.w (w does not feed through), b.z -> a.u (u does): b first, then a; b writes
    # w again once a's output is read.
    deps = {"a": {"y": ("u",)}, "b": {"z": ("v",)}, "s": {"x": ()}}
    cons = [con("a.y", "b.w"), con("b.z", "a.u"), con("s.x", "b.v")]
    plan = plan_steps(["a", "b", "s"], deps, cons)
    assert plan.feedthrough == ("b", "a")
    assert plan.rewrite == ("b",) and plan.jacobi_breaks == ()
    assert "written again at the end for b" in plan.describe()


def test_the_loop_break_cuts_a_connection_of_the_cycle() -> None:
    # a <-> b is the loop; b -> c hangs off it and must not be cut (c is first in file order).
    deps = {"c": {"y": ("u",)}, "a": {"y": ("u",)}, "b": {"y": ("u",)}}
    cons = [con("a.y", "b.u"), con("b.y", "a.u"), con("b.y", "c.u")]
    plan = plan_steps(["c", "a", "b"], deps, cons)
    assert plan.jacobi_breaks == (con("b.y", "a.u"),)
    assert plan.feedthrough == ("a", "b", "c")


def test_each_algebraic_loop_is_broken_once() -> None:
    deps = {n: {"y": ("u",), "z": ("v",)} for n in "abcd"}
    cons = [con("c.y", "d.u"), con("d.y", "c.u"), con("a.y", "b.u"), con("b.y", "a.u"),
            con("b.z", "c.v")]
    plan = plan_steps(["c", "d", "a", "b"], deps, cons)
    assert set(plan.jacobi_breaks) == {con("d.y", "c.u"), con("b.y", "a.u")}
    assert plan.feedthrough.index("b") < plan.feedthrough.index("c")


def test_a_self_loop_is_broken() -> None:
    deps = {"a": {"y": ("u",)}}
    plan = plan_steps(["a"], deps, [con("a.y", "a.u")])
    assert plan.jacobi_breaks == (con("a.y", "a.u"),) and plan.feedthrough == ("a",)
