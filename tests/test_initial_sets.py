"""The initial set X₀ = box ∩ {g ≥ 0} is honoured wherever certification uses it, and
``initial safe`` makes X₀ = C_ω ∩ X.

The plant is ẋ = −x + d in the plane (states x1, x2, domain [−1.5, 1.5]²), with r = ‖x‖:
ṙ ≤ −r + δ for ‖d‖ ≤ δ, and = when d points outwards.  For the safe set {r² ≤ R²} the CBF
quotient of Theorem 1, (∇h·f + γh)/‖∇h‖ = (2r² + γ(R² − r²))/(2r), is smallest on r = R for
every γ ≥ 1, where it equals R: the exact radius of G[0,b] (R² − r² ≥ 0) from any X₀ ⊆ C is R.
"""

from __future__ import annotations

import math

import pytest

from stlc.certify import CertifyOptions, certify_task
from stlc.errors import SpecError
from stlc.model import model_from_text
from stlc.spec import ir
from stlc.task import load_task

PLANE = ("name: plane\nstates:\n  - {name: x1, min: -1.5, max: 1.5}\n  - {name: x2, min: -1.5, max: 1.5}\n"
         "dynamics:\n  x1: -x1\n  x2: -x2\n")
BALL = "initial x1 in [-1, 1]\ninitial x2 in [-1, 1]\ninitial norm(x1, x2) <= {r}\n"


def task_of(text: str):
    return load_task(text, model_from_text(PLANE, source="plane.yaml"))


def assumption(c, name: str):
    (a,) = [a for a in c.assumptions if a.name == name]
    return a


def test_initial_safe_is_the_safe_set_of_the_G0b_conjuncts():
    """``initial safe`` lowers to one constraint per literal of ω (here p and ¬q), and the
    printed spec states them as `initial` lines."""
    task = task_of("predicate p = 1 - x1^2 - x2^2 >= 0\npredicate q = x1 - 0.9 > 0\ninitial safe\n"
                   "spec = G[0,2] (p & !q) & F[0,1] p\n")
    cons = task.spec.initial_constraints
    assert [(c.expr, c.strict) for c in cons] == [
        (task.spec.predicate("p").expr, False),
        (ir.Neg(task.spec.predicate("q").expr), False),      # ¬(q > 0) is −q ≥ 0
    ]
    from stlc.spec import print_spec

    assert "initial 1 - x1 ^ 2 - x2 ^ 2 >= 0\ninitial -(x1 - 0.9) >= 0\n" in print_spec(task.spec)
    assert cons[0].span is not None and cons[0].span.line == 3
    inside = task.initial.contains([[0.0, 0.0], [0.95, 0.0], [0.8, 0.7]])
    assert inside.tolist() == [True, False, False]


def test_initial_safe_with_a_disjunction_is_one_max_expression():
    task = task_of("predicate p = x1 >= 0.5\npredicate q = x2 >= 0.5\ninitial safe\nspec = G[0,1] (p | q)\n")
    (c,) = task.spec.initial_constraints
    assert isinstance(c.expr, ir.Call) and c.expr.fn == "max"
    assert task.initial.contains([[0.6, 0.0], [0.0, 0.6], [0.0, 0.0]]).tolist() == [True, True, False]


def test_initial_safe_without_a_G0b_conjunct_is_a_located_error():
    with pytest.raises(SpecError) as e:
        task_of("predicate p = x1 >= 0\ninitial safe\nspec = F[0,1] p\n")
    assert e.value.span is not None and e.value.span.line == 2
    assert "G[0,b]" in e.value.message
    with pytest.raises(SpecError) as e:
        task_of("predicate p = x1 >= 0\ninitial safe\nspec = G[0,1] F[0,1] p\n")
    assert e.value.span.line == 2 and "Boolean combination" in e.value.message


def test_initial_safe_certifies_theorem_1_on_the_safe_set_itself():
    """X₀ = C_ω: the containment X₀ ⊆ C_ω holds by definition (an interval bound of h over
    {h ≥ 0} could never prove it: h reaches 0 there), and δ⁰ certifies within 10 % of R = 1."""
    task = task_of("predicate p = 1 - x1^2 - x2^2 >= 0\ninitial safe\nspec = G[0,2] p\n")
    (c,) = certify_task(task, CertifyOptions(methods=("delta0_region",))).conjuncts
    assert c.certified is not None and 0.9 <= c.certified <= 1.0
    a = assumption(c, "initial set in certified set")
    assert a.status == "verified" and "by its definition" in a.detail


def test_a_ball_X0_inside_a_ball_safe_set_is_certified():
    """X₀ = the ball of radius 0.9 (its box is [−1, 1]², whose corners lie outside the safe ball
    of radius 1): the containment is checked on the ball, not on the box."""
    task = task_of("predicate p = 1 - x1^2 - x2^2 >= 0\n" + BALL.format(r=0.9) + "spec = G[0,2] p\n")
    (c,) = certify_task(task, CertifyOptions(methods=("delta0_region",))).conjuncts
    assert c.certified is not None and 0.9 <= c.certified <= 1.0
    a = assumption(c, "initial set in certified set")
    assert a.status == "verified"
    lower = float(a.detail.split(">= ")[1].split()[0])
    assert 0.18 <= lower <= 1 - 0.9 ** 2        # min of p over the ball is 0.19


@pytest.mark.slow  # the δ⁰ region on a ball X₀ (~1 s idle)
def test_an_X0_that_touches_the_boundary_says_zero_margin():
    """The ball of radius 1 touches p = 0: no interval bound proves p ≥ 0 on it, and the reason
    says so instead of printing an outward-rounding artefact."""
    task = task_of("predicate p = 1 - x1^2 - x2^2 >= 0\n" + BALL.format(r=1) + "spec = G[0,2] p\n")
    (c,) = certify_task(task, CertifyOptions(methods=("delta0_region",))).conjuncts
    assert c.certified is None
    text = " ".join(a.detail for a in c.assumptions) + " " + str(c.details)
    assert "zero margin on X₀" in text
    assert "e-32" not in text and "e-30" not in text


def test_cells_outside_X0_are_dropped_by_the_polyline_tubes():
    """G[0,1] (1.2 − r² ≥ 0) from the unit ball: the corners of its box (r² = 2) violate the
    task at t = 0, so from the box nothing is certified; the cells that lie provably outside the
    ball are dropped, and from the ball the tubes certify a radius below the exact √1.2."""
    spec = "predicate p = 1.2 - x1^2 - x2^2 >= 0\n{init}spec = G[0,1] p\n"
    box = task_of(spec.format(init="initial x1 in [-1, 1]\ninitial x2 in [-1, 1]\n"))
    (c_box,) = certify_task(box, CertifyOptions(methods=("polyline",))).conjuncts
    assert c_box.certified is None
    ball = task_of(spec.format(init=BALL.format(r=1)))
    (c_ball,) = certify_task(ball, CertifyOptions(methods=("polyline",))).conjuncts
    assert c_ball.certified is not None and 0.3 <= c_ball.certified <= math.sqrt(1.2)


def test_the_linearised_tube_starts_from_the_proven_hull_of_X0():
    """X₀ = the box [−1, 1]² cut by x1 + x2 ≤ −1.5 lies in the corner near (−1, −1): its proven
    hull is [−1, −0.5]², and G[0,1] (x1 ≤ 0.4) holds from it under d, though not from the box."""
    from stlc.certify.sets import initial_hull

    task = task_of("initial x1 in [-1, 1]\ninitial x2 in [-1, 1]\ninitial x1 + x2 <= -1.5\n"
                   "spec = G[0,1] (x1 <= 0.4)\n")
    lo, hi = initial_hull(task)
    assert lo == pytest.approx([-1, -1]) and hi == pytest.approx([-0.5, -0.5], abs=1e-6)
    (c,) = certify_task(task, CertifyOptions(methods=("linearised",))).conjuncts
    # worst case: x1(0) = −0.5, d = +δ: x1(t) = −0.5e^{−t} + δ(1 − e^{−t}) ≤ 0.4 on [0, 1]
    exact = (0.4 + 0.5 * math.exp(-1)) / (1 - math.exp(-1))
    assert c.certified is not None and 0.9 * exact <= c.certified <= exact


@pytest.mark.parametrize("command", ["check", "simulate", "falsify"])
def test_an_unbounded_formula_is_refused_before_the_work(tmp_path, command, run_stlc):
    (tmp_path / "plane.yaml").write_text(PLANE)
    spec = tmp_path / "unbounded.stl"
    spec.write_text("model ./plane.yaml\npredicate p = x1 <= 1\nspec = G[0,1] p & F p\n")
    r = run_stlc(command, spec, cwd=tmp_path)
    assert r.returncode == 2, r.stderr
    assert "unbounded.stl:3:19: error: `F p` has no time bound" in r.stderr
    assert "^^^" in r.stderr and "parse and compile" not in r.stderr.split("error:")[1]


def test_a_domain_line_outside_the_model_box_is_located(tmp_path, run_stlc):
    (tmp_path / "plane.yaml").write_text(PLANE)
    spec = tmp_path / "wide.stl"
    spec.write_text("model ./plane.yaml\ndomain x1 in [-1, 1]\ndomain x2 in [-2, 2]\nspec = G[0,1] (x1 <= 1)\n")
    r = run_stlc("check", spec, cwd=tmp_path)
    assert r.returncode == 2
    assert "wide.stl:3:1: error: domain x2 in [-2, 2] is not inside the model's box [-1.5, 1.5]" in r.stderr


def test_a_state_without_an_initial_line_is_warned_about():
    from stlc.task import initial_warnings

    task = task_of("initial x1 in [-0.1, 0.1]\nspec = G[0,1] (x1 <= 1)\n")
    assert initial_warnings(task) == ["X₀ uses the whole domain for x2, [-1.5, 1.5] (the spec has no "
                                      "`initial x2 in [lo, hi]` line)"]
    both = task_of("initial x1 in [-0.1, 0.1]\ninitial x2 in [0, 0]\nspec = G[0,1] (x1 <= 1)\n")
    assert initial_warnings(both) == []
    ball = task_of("initial norm(x1, x2) <= 0.5\nspec = G[0,1] (x1 <= 1)\n")
    assert initial_warnings(ball) == []       # the constraint bounds every state


def test_check_prints_the_initial_warning(tmp_path, run_stlc):
    (tmp_path / "plane.yaml").write_text(PLANE)
    spec = tmp_path / "half.stl"
    spec.write_text("model ./plane.yaml\ninitial x1 in [-0.1, 0.1]\nspec = G[0,1] (x1 <= 1)\n")
    r = run_stlc("certify", spec, cwd=tmp_path)
    assert r.returncode in (0, 1), r.stderr
    assert "stlc certify: warning: X₀ uses the whole domain for x2" in r.stderr
