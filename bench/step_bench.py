"""The whole controller step against its neighbours and its floor, side by side in one run.

::

    python -m bench.step_bench [--cases small,large] [--steps N] [--replay K] [--json FILE]

For each case (``small``: the thesis triangle, nominal, 4 craft; ``large``: the
scaling grid of 1024 members) it times our fastest controller (``rti_daqp``)
in the closed loop as a user runs it, runs the same loop again with its solver
calls recorded (parameters and warm guess; the recording is not timed), and
replays the same OCPs through

- **floor**: our QP back end alone on the very QPs of our RTI (the same
  linearisation): the compiled equality step, and DAQP where its point fails
  the gate, by wall time; and DAQP alone on every block, by its own clocks
  (setup + solve, no Python in between), summed over craft;
- **sqpmethod+qrqp**: what a CasADi user writes first, one ``nlpsol("sqpmethod",
  qpsol="qrqp")`` per craft on the SX block, warm-started from our guess,
  summed over craft;
- **do-mpc**: ``MPC.make_step`` on the same spatial model, tracking weights,
  input bounds, horizon and references, one MPC per craft (its own
  transcription: ``N - 1`` collocation intervals of degree 2 over the horizon,
  its input-move penalty K_U |dU|^2, IPOPT), summed over craft
  (``pip install -e ".[bench]"``; reported as not installed otherwise).

A second table measures the floor's alternatives per QP on the same QPs:
``daqp.solve`` as our loop calls it and DAQP's own clocks, DAQP's workspace API
(``daqp.Model.update`` + ``solve``), ``daqp.solve`` on two threads, and the
condensed QP: the states eliminated by the equalities (batched NumPy), then DAQP
on the QP left in the inputs, with its distance to the full QP's step.

Every row gives median and max per step, its ratio to our controller step
(median over median) and what it solved (status, failures). The closed loop's
own row gives its status and max formation error: a time without its
accuracy is not a result. Replays beyond ``--replay`` steps (and, for do-mpc
and sqpmethod at 1024 members, beyond the first ``--craft`` craft, scaled to
all) are stated in the table. Each case's heading also gives its setup: the
validation with its reference tables made anew, the validation of a later
process (large tables mapped from the disk cache) and the OCP + solver build. A
benchmark, not a test: run it on a quiet machine.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
import warnings
from dataclasses import replace
from unittest import mock

import numpy as np

CASES = {
    "small": {"name": "nominal, triangle (4 craft)", "over": {}},
    "large": {"name": "scaling, grid of 1024 members", "over": {
        "scenario": "scaling", "formation": {"kind": "grid", "size": 1024, "spacing": 0.6}}},
}


def _config(case: str, steps: int):
    from hoverform import scenarios
    from hoverform.config import FormationConfig, RunConfig, SolverConfig

    over = CASES[case]["over"]
    kw = {"solver": SolverConfig(name="rti_daqp"), "max_steps": steps}
    if "scenario" in over:
        kw["scenario"] = scenarios.get(over["scenario"])
    if "formation" in over:
        kw["formation"] = FormationConfig(**over["formation"])
    return RunConfig(**kw)


def closed_loop(case: str, steps: int, record: int | None = None):
    """(setup, result, calls, setup times): our fastest controller in the closed loop as a user
    runs it (timed), then the same loop again on a fresh build with its first ``record`` solves
    recorded (parameters and warm guess; all of them by default) for the replays, so that the
    recording is not inside the timed step. The loop is deterministic: the second run's inputs
    are the first's, bit for bit (checked). Setup: validation with its reference tables made
    anew (the disk cache pointed at an empty folder), validation again as a later process that
    finds them on disk (large tables only: ``reference.DISK_MIN``), and the build (OCP +
    solver). A job's setup is the last two; the build alone when its sweep validated it in-process."""
    from hoverform import reference
    from hoverform.loop import ClosedLoop
    from hoverform.plant import Plant
    from hoverform.run import build, initial_state, validate

    cfg = _config(case, steps)
    with tempfile.TemporaryDirectory() as tmp, mock.patch.dict(os.environ, HOVERFORM_CACHE=tmp):
        reference.forget()          # tables made here, not kept from an earlier case or run
        t0 = time.perf_counter()
        validate(cfg)
        reference.forget()          # as a new process: from disk if they are large (their write waited for)
        t1 = time.perf_counter()
        checked = validate(cfg)
        t2 = time.perf_counter()
    su = build(checked)             # in the user's cache: compiled code is reused as in a job
    t3 = time.perf_counter()
    refs = checked.refs
    setup_s = {"setup_s": t3 - t1, "setup_tables_s": t1 - t0, "setup_tables_disk_s": t2 - t1,
               "setup_build_s": t3 - t2, "tables_on_disk": len(refs.offsets) * len(refs.sigma) >= reference.DISK_MIN}

    def plant():
        return Plant(cfg.plant.vehicle(cfg.vehicle), initial_state(su), cfg.plant.substeps, 0.0, 0)

    result = ClosedLoop(su, plant()).run()
    n = min(steps if record is None else record, result.summary["n_steps"])
    again = build(replace(checked, cfg=replace(checked.cfg, max_steps=n)))
    solver, calls = again.controller.solver, []
    inner = solver.solve

    def recording(p, x0):
        calls.append((np.array(p, copy=True), np.array(x0, copy=True)))
        return inner(p, x0)

    solver.solve = recording
    rec = ClosedLoop(again, plant()).run().steps
    timed = result.steps[result.steps.step < n]
    if not all(np.array_equal(timed[c].to_numpy(), rec[c].to_numpy()) for c in ("tau1", "tau2")):
        raise RuntimeError(f"{case}: the recorded run's inputs differ from the timed run's")
    return su, result, calls, setup_s


def _stats(per_step: list) -> tuple[float, float]:
    x = np.asarray(per_step, float)
    return (float(np.median(x)), float(np.max(x))) if len(x) else (float("nan"), float("nan"))


def floor(su, calls: list, replay: int, daqp_alone: bool = False) -> dict:
    """Our QP back end alone on the QPs of our RTI at the recorded points, warm-started as in
    the loop: its wall time per step (the compiled equality step, DAQP where its point fails the
    gate: a bound or inequality violated, or the equalities' residual above primal_tol).
    ``daqp_alone``: DAQP on every block instead, by its own clocks (summed over craft)."""
    rti = _rti(su, equality_step=not daqp_alone)
    per_step, bad, by_daqp = [], 0, 0
    for q, J, bl, bu in _qps(rti, calls, replay):
        t0 = time.perf_counter()
        res = rti.qp.solve(q, J, bl, bu)
        per_step.append(res.clock if daqp_alone else time.perf_counter() - t0)
        bad += int(np.isnan(res.dz).any(axis=1).sum())
        by_daqp += len(rti.qp.lam) if not daqp_alone else 0
    note = f"{len(per_step)} steps, {bad} QPs not solved"
    if not daqp_alone:
        note += f"; {by_daqp} of {len(per_step) * rti.n} QPs went to DAQP (the equality step failed its gate)"
    return {"per_step": per_step, "note": note}


def _rti(su, **options):
    """A fresh copy of our RTI (its own QP back end and warm start) on the run's NLP, with
    ``options`` over the run's solver options."""
    from hoverform.solvers import make

    cfg = su.cfg.solver
    rti = make(replace(cfg, options={**cfg.options, **options}) if options else cfg)
    rti.build(su.controller.ocp.nlp)
    if getattr(rti.qp, "step", None) is not None:
        rti.qp.step.fn      # the back end's own equality step, compiled before any timing (the loop's is in rti.lin)
    return rti


def _qps(rti, calls: list, replay: int):
    """Per recorded step (after the untimed first plan): the (q, J, bl, bu) of rti's QPs there,
    copied (the compiled linearisation's outputs are views of one buffer, valid until its next call)."""
    for p, x0 in calls[1:replay + 1]:
        q, J, bl, bu, _ = rti.qp_at(x0.reshape(rti.n, rti.nz), p.reshape(rti.n, rti.np_))
        yield np.array(q), np.array(J, order="C"), rti.qp.clip(bl), rti.qp.clip(bu)


def qp_variants(su, calls: list, replay: int, craft: int) -> dict:
    """Per QP (us): DAQP called as our loop calls it, its own clocks, its workspace API
    (daqp.Model.update + solve), two threads, and the condensed alternative: the states
    eliminated by the equalities (batched NumPy) and DAQP on the QP left in the inputs."""
    from concurrent.futures import ThreadPoolExecutor

    import daqp

    from hoverform.ocp.spatial import NZ
    from hoverform.spatial import N_XI

    rti = _rti(su)
    data = [(q, rti.qp.dense_J(J), bl, bu) for q, J, bl, bu in _qps(rti, calls, replay)]
    H, sense, k = rti.qp.H, rti.qp.sense, min(craft, rti.n)
    rows = {}

    def each(fn):
        times = []
        for q, J, bl, bu in data:
            t0 = time.perf_counter()
            fn(q, J, bl, bu)
            times.append((time.perf_counter() - t0) / k)
        return times

    clocks = []

    def plain(q, J, bl, bu):
        for i in range(k):
            _, _, _, info = daqp.solve(H, q[i], J[i], bu[i], bl[i], sense)
            clocks.append(info["setup_time"] + info["solve_time"])
    rows["daqp.solve from Python (cold)"] = {"per_qp": each(plain), "note": "wall per QP"}
    rows["  its own clocks (setup + solve)"] = {"per_qp": clocks, "note": "DAQP's info"}
    q0, J0, bl0, bu0 = data[0]
    models = []
    for i in range(k):
        m = daqp.Model()
        m.setup(H, q0[i], J0[i], bu0[i], bl0[i], sense)
        models.append(m)

    def workspace(q, J, bl, bu):
        for i in range(k):
            models[i].update(f=q[i], A=J[i], bupper=bu[i], blower=bl[i])
            models[i].solve()
    rows["daqp.Model update(A) + solve"] = {"per_qp": each(workspace), "note": "the workspace API, warm"}
    with ThreadPoolExecutor(2) as ex:
        def threads(q, J, bl, bu):
            list(ex.map(lambda i: daqp.solve(H, q[i], J[i], bu[i], bl[i], sense), range(k)))
        rows["daqp.solve on 2 threads"] = {"per_qp": each(threads), "note": "daqp.solve holds the GIL"}
    state = np.array([c % NZ < N_XI for c in range(rti.nz)])
    xs, us = np.flatnonzero(state), np.flatnonzero(~state)
    eq, ineq = np.flatnonzero(sense[rti.nz:] == 5), np.flatnonzero(sense[rti.nz:] != 5)
    boxed = xs[(np.abs(data[0][2][0, xs]) < rti.qp.inf) | (np.abs(data[0][3][0, xs]) < rti.qp.inf)]
    condensed, gap = [], 0.0

    def condense(q, J, bl, bu):
        """Eliminate the states by the equalities: dz = z0 + T du (batched), the QP left in du."""
        J, nu = J[:k], len(us)
        sol = np.linalg.solve(J[:, eq][:, :, xs], np.concatenate([bl[:k, rti.nz + eq, None], -J[:, eq][:, :, us]], axis=2))
        T = np.zeros((k, rti.nz, nu))
        T[:, xs], T[:, us] = sol[:, :, 1:], np.eye(nu)
        z0 = np.zeros((k, rti.nz))
        z0[:, xs] = sol[:, :, 0]
        Tt = np.swapaxes(T, 1, 2)
        A = np.concatenate([T[:, boxed], J[:, ineq] @ T], axis=1)
        off = np.concatenate([z0[:, boxed], np.einsum("nij,nj->ni", J[:, ineq], z0)], axis=1)
        lo = np.concatenate([bl[:k, us], np.c_[bl[:k, boxed], bl[:k, rti.nz + ineq]] - off], axis=1)
        hi = np.concatenate([bu[:k, us], np.c_[bu[:k, boxed], bu[:k, rti.nz + ineq]] - off], axis=1)
        condensed.append((Tt @ H @ T, np.einsum("nij,nj->ni", Tt, q[:k] + z0 @ H), A, lo, hi, T, z0))
    rows["condensed: the states eliminated (NumPy, batched)"] = {
        "per_qp": each(condense), "note": f"{len(xs)} x {len(xs)} solve, {len(us)} + 1 right sides per block"}
    plain_sense = np.zeros(len(us) + len(boxed) + len(ineq), np.int32)

    solved = []

    def solve_condensed(q, J, bl, bu):
        Hc, qc, A, lo, hi, T, z0 = condensed.pop(0)
        out = []
        for i in range(k):
            du, _, flag, _ = daqp.solve(np.ascontiguousarray(Hc[i]), qc[i], np.ascontiguousarray(A[i]),
                                        np.minimum(hi[i], rti.qp.inf), np.maximum(lo[i], -rti.qp.inf), plain_sense)
            out.append(z0[i] + T[i] @ du if flag == 1 else np.full(rti.nz, np.nan))
        solved.append(out)
    per_qp = each(solve_condensed)
    for (q, J, bl, bu), out in zip(data, solved):      # against the full QPs (untimed), 4 blocks a step
        for i in range(min(k, 4)):
            full = daqp.solve(H, q[i], J[i], bu[i], bl[i], sense)[0]
            gap = max(gap, float(np.max(np.abs(out[i] - full))))
    rows[f"  + daqp.solve on the condensed QP ({len(us)} variables)"] = {
        "per_qp": per_qp, "note": f"wall per QP; largest gap to the full QP's step {gap:.1e} (4 blocks a step)"}
    return {"rows": rows, "note": f"{len(data)} steps x {k} of {rti.n} blocks"}


def qp_table(res: dict) -> str:
    lines = [f"QP back-end alternatives on the same QPs ({res['note']}):", "",
             "| what | median (us) | max (us) | notes |", "|---|---|---|---|"]
    for name, row in res["rows"].items():
        med, mx = _stats(row["per_qp"])
        lines.append(f"| {name} | {med * 1e6:.1f} | {mx * 1e6:.1f} | {row['note']} |")
    return "\n".join(lines)


def _blocks(su):
    nlp = su.controller.ocp.nlp
    b = nlp.blocks
    return b, len(b.lbz), b.fn.size1_in(1)


def sqpmethod(su, calls: list, replay: int, craft: int) -> dict:
    """One CasADi sqpmethod + qrqp per craft on the SX block, warm from our guess."""
    import casadi as ca

    b, nz, npar = _blocks(su)
    z, p = ca.SX.sym("z", nz), ca.SX.sym("p", npar)
    f, g = b.fn(z, p)
    opts = {"qpsol": "qrqp", "qpsol_options": {"print_iter": False, "print_header": False, "error_on_fail": False},
            "print_header": False, "print_iteration": False, "print_time": False, "print_status": False,
            "error_on_fail": False}
    k = min(craft, b.n)
    solvers = [ca.nlpsol(f"sqp{i}", "sqpmethod", {"x": z, "p": p, "f": f, "g": g}, opts) for i in range(k)]
    per_step, ok, n = [], 0, 0
    for pv, x0 in calls[1:replay + 1]:
        X, P = x0.reshape(b.n, nz), pv.reshape(b.n, npar)
        total = 0.0
        for i in range(k):
            t0 = time.perf_counter()
            solvers[i](x0=X[i], p=P[i], lbx=b.lbz, ubx=b.ubz, lbg=b.lbg, ubg=b.ubg)
            total += time.perf_counter() - t0
            ok += bool(solvers[i].stats().get("success", False))
            n += 1
        per_step.append(total * b.n / k)
    scaled = f", measured on {k} of {b.n} craft and scaled" if k < b.n else ""
    return {"per_step": per_step, "note": f"{len(per_step)} steps{scaled}; {ok}/{n} solves converged"}


def dompc(su, calls: list, replay: int, craft: int) -> dict:
    """do-mpc's make_step on the same spatial model and cost, one MPC per craft."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            import do_mpc
    except ImportError:
        return {"per_step": [], "note": 'not installed: pip install -e ".[bench]"'}
    import casadi as ca

    from hoverform import spatial

    vp, mpc_cfg = su.cfg.vehicle, su.cfg.mpc
    b, nz, npar = _blocks(su)
    N, H = su.controller.ocp.N, mpc_cfg.horizon
    k = min(craft, b.n)
    data = {"kappa": np.zeros((k, N)), "dref": np.zeros((k, N)), "uref": np.zeros((k, N))}
    nodes = np.asarray(su.controller.ocp.coll.tau)           # [-1, 1]
    s_nodes = (nodes + 1.0) * H / 2.0

    def make(i):
        model = do_mpc.model.Model("continuous", "SX")
        xi = model.set_variable("_x", "xi", shape=(5, 1))
        U = model.set_variable("_u", "U", shape=(2, 1))
        kap, dref, uref = (model.set_variable("_tvp", name) for name in ("kappa", "dref", "uref"))
        model.set_rhs("xi", spatial.rates(xi, U, kap, vp, lib=ca))
        model.setup()
        m = do_mpc.controller.MPC(model)
        m.settings.n_horizon = N - 1
        m.settings.t_step = H / (N - 1)
        m.settings.state_discretization = "collocation"
        m.settings.collocation_deg = 2
        m.settings.store_full_solution = False
        m.settings.supress_ipopt_output()
        lterm = mpc_cfg.K_d * (xi[3] - dref) ** 2 + mpc_cfg.K_u * (xi[0] - uref) ** 2
        m.set_objective(lterm=lterm, mterm=ca.DM(0))
        m.set_rterm(U=mpc_cfg.K_U)
        m.bounds["lower", "_u", "U"] = np.array([vp.tau1_min, -vp.tau2_max])
        m.bounds["upper", "_u", "U"] = np.array([vp.tau1_max, vp.tau2_max])
        tvp = m.get_tvp_template()

        def tvp_fun(_t):
            for j in range(N):        # do-mpc's stages, read off our nodes (same horizon, same data)
                at = j * H / (N - 1)
                for name in ("kappa", "dref", "uref"):
                    tvp["_tvp", j, name] = float(np.interp(at, s_nodes, data[name][i]))
            return tvp

        m.set_tvp_fun(tvp_fun)
        with warnings.catch_warnings():   # do-mpc's setup calls numpy on CasADi symbols (CasADi >= 3.8 warns)
            warnings.filterwarnings("ignore", category=FutureWarning, module="casadi")
            m.setup()
        return m

    t0 = time.perf_counter()
    ctrls = [make(i) for i in range(k)]
    setup_s = time.perf_counter() - t0
    per_step, failed = [], 0
    for step, (pv, _) in enumerate(calls[:replay + 1]):
        P = pv.reshape(b.n, npar)[:k]
        xi0 = P[:, :5]
        for j, name in enumerate(("kappa", "dref", "uref")):
            data[name][:] = P[:, 5 + j * N:5 + (j + 1) * N]
        total = 0.0
        for i, m in enumerate(ctrls):
            if step == 0:
                m.x0 = xi0[i]
                m.set_initial_guess()
            t1 = time.perf_counter()
            m.make_step(xi0[i])
            total += time.perf_counter() - t1
            failed += not bool(m.solver_stats.get("success", False))
        if step:                       # the first call (cold, like our untimed first plan) is not timed
            per_step.append(total * b.n / k)
    scaled = f", measured on {k} of {b.n} craft and scaled" if k < b.n else ""
    return {"per_step": per_step, "note": f"{len(per_step)} steps{scaled}; {failed} solves not successful; "
                                          f"setup {setup_s:.1f} s"}


def run_case(case: str, steps: int, replay: int, craft: int) -> dict:
    su, result, calls, setup_s = closed_loop(case, steps, record=replay + 1)
    s, st = result.summary, result.steps
    vc = st[st.craft == 0]
    ours_step = vc.t_step.to_numpy()[1:]
    ours_solve = vc.solve_time.to_numpy()[1:]
    out = {"case": CASES[case]["name"], "status": s["status"], "reached_end": s["reached_end"],
           "n_steps": s["n_steps"], "formation_err_max_m": s["formation_err_max_m"],
           **setup_s, "rows": {}}
    out["rows"]["ours: controller step (rti_daqp)"] = {"per_step": list(ours_step), "note": "measurement to inputs"}
    out["rows"]["ours: solve (rti_daqp)"] = {"per_step": list(ours_solve), "note": "linearise + QPs"}
    out["rows"]["floor: our QP back end on the same QPs"] = floor(su, calls, replay)
    out["rows"]["DAQP alone on the same QPs (its clocks)"] = floor(su, calls, replay, daqp_alone=True)
    out["rows"]["CasADi sqpmethod+qrqp per craft (SX)"] = sqpmethod(su, calls, min(replay, 20), craft)
    out["rows"]["do-mpc make_step per craft"] = dompc(su, calls, min(replay, 20), craft)
    out["qp"] = qp_variants(su, calls, min(replay, 20), max(craft, 64))
    return out


def table(res: dict) -> str:
    ref = _stats(res["rows"]["ours: controller step (rti_daqp)"]["per_step"])[0]
    lines = [f"### {res['case']}: status {res['status']}, reached end {res['reached_end']}, "
             f"{res['n_steps']} steps, max formation error {res['formation_err_max_m']:.4f} m, "
             f"setup {res['setup_s']:.2f} s (validation {res['setup_tables_disk_s']:.2f} s, its reference "
             f"tables {'mapped from disk' if res['tables_on_disk'] else 'made anew (small: not kept on disk)'}, "
             f"then OCP + solver {res['setup_build_s']:.2f} s); the first run's validation, making the tables, "
             f"{res['setup_tables_s']:.1f} s", "",
             "| what | median (ms) | max (ms) | × our step | notes |", "|---|---|---|---|---|"]
    for name, row in res["rows"].items():
        med, mx = _stats(row["per_step"])
        ratio = f"{med / ref:.2f}" if np.isfinite(med) and ref > 0 else "—"
        cells = f"{med * 1e3:.3f} | {mx * 1e3:.3f}" if np.isfinite(med) else "— | —"
        lines.append(f"| {name} | {cells} | {ratio} | {row['note']} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m bench.step_bench", description=__doc__.split("\n\n")[0])
    p.add_argument("--cases", default="small,large", help="comma list of: " + ", ".join(CASES))
    p.add_argument("--steps", type=int, default=300, help="closed-loop steps per case (default 300)")
    p.add_argument("--replay", type=int, default=100, help="steps replayed through the floor (default 100; "
                                                           "sqpmethod and do-mpc: at most 20)")
    p.add_argument("--craft", type=int, default=16, help="craft replayed through sqpmethod and do-mpc at most")
    p.add_argument("--json", default=None, help="also write the per-step figures here")
    args = p.parse_args(argv)
    cases = [c.strip() for c in args.cases.split(",") if c.strip()]
    bad = [c for c in cases if c not in CASES]
    if bad or not cases:
        print(f"bench.step_bench: error: unknown case {bad[0] if bad else args.cases!r} "
              f"(cases: {', '.join(CASES)})", file=sys.stderr)
        return 2
    for name, v in (("--steps", args.steps), ("--replay", args.replay), ("--craft", args.craft)):
        if v < 1:
            print(f"bench.step_bench: error: {name} {v} must be >= 1", file=sys.stderr)
            return 2
    results = []
    for c in cases:
        res = run_case(c, args.steps, args.replay, args.craft)
        results.append(res)
        print(table(res) + "\n\n" + qp_table(res["qp"]) + "\n", flush=True)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(results, f, default=float)
    return 0


if __name__ == "__main__":
    sys.exit(main())
