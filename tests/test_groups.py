"""Independent groups: the builder's QP reports the connected components of its robots
(problem.components, QP.groups), and DAQP solves each group as its own QP (backends.daqp
_plan): the same answer as the whole QP, to 1e-12, along recorded closed loops."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from scara_qp import make_backend, simulate
from scara_qp.backends.daqp import _plan
from scara_qp.model import scenario
from scara_qp.model.problem import components


def labels(N: int, edges: list[tuple[int, int]]) -> np.ndarray:
    i = np.array([a for a, _ in edges], dtype=np.int64)
    j = np.array([b for _, b in edges], dtype=np.int64)
    out = np.empty(N, dtype=np.int64)
    count = components(i, j, out)
    assert count == out.max() + 1 if N else count == 0
    return out


def test_components_of_a_hand_made_graph() -> None:
    """Known components, numbered by their first robot; a row inside one robot pair twice, a
    cycle, an edge given high-to-low, robots without rows alone."""
    edges = [(0, 1), (1, 2), (2, 0), (0, 1), (6, 4), (4, 5), (8, 9)]
    np.testing.assert_array_equal(labels(11, edges), [0, 0, 0, 1, 2, 2, 2, 3, 4, 4, 5])
    np.testing.assert_array_equal(labels(4, []), [0, 1, 2, 3])
    np.testing.assert_array_equal(labels(5, [(4, 0), (3, 1), (2, 4)]), [0, 1, 0, 1, 0])


def test_plan_packs_components_in_order() -> None:
    """DAQP's groups: the components in the order of their first robot ({0, 1}, {2}, {3},
    {4, 5, 6}, {7} here), each alone with least = 1, packed into groups of at least `least`
    robots otherwise (a short last group joins the one before), one group for least >= N;
    robots and rows in their order within a group."""
    i = np.array([0, 6, 4, 1], dtype=np.int64)
    j = np.array([1, 4, 5, 0], dtype=np.int64)

    def groups(least: int) -> tuple[list, list, list]:
        count, robots, start, rows, row_start, local = _plan(8, i, j, least)
        members = [robots[start[g] : start[g + 1]].tolist() for g in range(count)]
        taken = [rows[row_start[g] : row_start[g + 1]].tolist() for g in range(count)]
        return members, taken, local.tolist()

    members, taken, local = groups(1)
    assert members == [[0, 1], [2], [3], [4, 5, 6], [7]]
    assert taken == [[0, 3], [], [], [1, 2], []]
    assert local == [0, 1, 0, 0, 0, 1, 2, 0]
    members, taken, local = groups(3)
    assert members == [[0, 1, 2], [3, 4, 5, 6, 7]]
    assert taken == [[0, 3], [1, 2]] and local == [0, 1, 2, 0, 1, 2, 3, 4]
    for least in (8, 9):
        assert groups(least)[0] == [list(range(8))]


@pytest.mark.parametrize("spec", ["grid-64", "random-16:seed=3", "paper-encounter"])
def test_groups_are_the_connected_components(spec: str) -> None:
    """QP.groups against scipy's connected_components of the rows' robot graph, step by step."""
    trace = simulate(scenario.load(spec), make_backend("daqp"), steps=60, keep_qps=True)
    for qp in trace.qps:
        N = qp.n // 2
        graph = coo_matrix((np.ones(qp.m), (qp.robot_i, qp.robot_j)), shape=(N, N))
        count, theirs = connected_components(graph, directed=False)
        ours = qp.groups
        assert ours.max() + 1 == count
        # the same partition: a one-to-one map between the two labellings
        pairs = set(zip(ours.tolist(), theirs.tolist(), strict=True))
        assert len(pairs) == count


def recorded(spec: str, steps: int) -> list:
    return simulate(scenario.load(spec), make_backend("daqp"), steps=steps, keep_qps=True).qps


LAYOUTS = [("grid-64", 200)] + [(f"random-32:seed={seed}", 100) for seed in range(10)]


@pytest.mark.parametrize(("spec", "steps"), LAYOUTS)
@pytest.mark.parametrize("least", [1, 16])
def test_grouped_solve_is_the_whole_solve(spec: str, steps: int, least: int) -> None:
    """Along a recorded loop, grouped DAQP (every component alone, or the default packing) and
    the whole QP (each warm started from its own previous answers) give x, z and z_box within
    1e-12 and the same statuses; with every component alone most steps have several groups."""
    qps = recorded(spec, steps)
    grouped, whole = make_backend(f"daqp:groups={least}"), make_backend("daqp:groups=0")
    several = 0
    for qp in qps:
        a, b = grouped.solve(qp), whole.solve(qp)
        assert a.status is b.status
        for key in ("x", "z", "z_box"):
            np.testing.assert_allclose(getattr(a, key), getattr(b, key), rtol=0, atol=1e-12)
        several += _plan(qp.n // 2, qp.robot_i, qp.robot_j, least)[0] > 1
    if least == 1:
        assert several >= len(qps) // 2, several


def test_grouped_through_daqp_solve_is_the_c_entry() -> None:
    """c_api=false runs the same groups through daqp.solve: bit for bit the C entry's answers."""
    qps = recorded("grid-64", 40)
    c_entry, python = make_backend("daqp:groups=1"), make_backend("daqp:groups=1,c_api=false")
    assert python.path == "daqp.solve"
    for qp in qps:
        a, b = c_entry.solve(qp), python.solve(qp)
        for key in ("x", "z", "z_box"):
            assert np.array_equal(getattr(a, key), getattr(b, key))
        assert a.status is b.status and a.iterations == b.iterations
