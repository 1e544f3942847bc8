#!/usr/bin/env python3
"""Oracle test: smsnav's multibody library against Pinocchio 4.1 (PyPI `pin`).

For the chaser and two public robots from `example-robot-data` (panda: 7-DOF arm with prismatic
fingers and fixed frames; anymal: a base with four branches), hundreds of random floating-base
states go through `smsnav dynamics` and through Pinocchio, in four cases per robot: floating
base without gravity (the spacecraft), floating base with uniform gravity, and fixed base with
gravity, plus the floating base with joint armatures (reflected rotor inertias). Forward dynamics, inverse dynamics (with external wrenches), the inertia matrix, the bias
forces, a frame Jacobian and its bias acceleration must agree to <= 1e-12 relative (measured:
<= 2e-14). Every result must be present and finite: a missing result or a NaN fails the check.

Run it as `python3 tests/oracle/pinocchio_oracle.py --smsnav PATH`: it creates its own virtual
environment (SMSNAV_ORACLE_VENV, default $CARGO_TARGET_DIR/oracle-venv) on first use.
"""

import argparse
import json
import subprocess
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from oracle_env import REPO, ensure_venv  # noqa: E402

TOL = 1e-12  # measured worst: ~1e-14 (README); a few hundred times margin
GRAVITY = [0.3, -1.1, -9.81]  # off-axis on purpose


def robots():
    # example-robot-data installs only data files, under the cmeel prefix
    base = Path(sys.prefix).glob("lib/python3*/site-packages/cmeel.prefix/share/example-robot-data/robots")
    erd = next(base)
    return [
        ("chaser", REPO / "configs/robots/chaser.urdf", ["tool0", "ee_camera_optical"]),
        ("panda", erd / "panda_description/urdf/panda.urdf", ["panda_hand_tcp"]),
        ("anymal", erd / "anymal_b_simple_description/robots/anymal.urdf", ["RH_FOOT", "LF_FOOT"]),
    ]


def rel_err(a, b):
    """max |a − b| / max |b|; fails (raises) on a shape mismatch or any non-finite value."""
    import numpy as np

    a, b = np.asarray(a, float), np.asarray(b, float)
    if a.shape != b.shape:
        raise SystemExit(f"shape mismatch: smsnav {a.shape} vs Pinocchio {b.shape}")
    if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
        raise SystemExit("non-finite value in a result")
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-12))


def check_robot(smsnav: str, name: str, urdf: Path, frames, n_states: int, rng,
                floating: bool, gravity, armature: bool = False) -> dict:
    import numpy as np
    import pinocchio as pin

    if floating:
        model = pin.buildModelFromUrdf(str(urdf), pin.JointModelFreeFlyer())
    else:
        model = pin.buildModelFromUrdf(str(urdf))
    model.gravity = pin.Motion(np.asarray(gravity, float), np.zeros(3))
    data = model.createData()
    nb = 6 if floating else 0
    cmd = [smsnav, "dynamics", "--urdf", str(urdf), "--base", "floating" if floating else "fixed",
           "--gravity", ",".join(repr(float(g)) for g in gravity)]

    # our joint order comes from the tool; map every joint to Pinocchio's q/v indices by name
    probe = {"states": [], "jacobians": []}
    out = json.loads(subprocess.run(cmd, input=json.dumps(probe),
                                    capture_output=True, text=True, check=True).stdout)
    names = out["joint_names"]
    n, nv = len(names), out["nv"]
    assert nv == model.nv, f"{name}: nv {nv} vs Pinocchio {model.nv}"
    jids = [model.getJointId(j) for j in names]
    if armature:  # reflected rotor inertias, one per joint
        arm = [0.2 + 0.1 * k for k in range(n)]
        cmd += ["--armature", ",".join(repr(a) for a in arm)]
        for k, jid in enumerate(jids):
            model.armature[model.joints[jid].idx_v] = arm[k]
        data = model.createData()
    for j, jid in zip(names, jids):
        assert jid < model.njoints, f"{name}: joint {j} unknown to Pinocchio"
        assert model.joints[jid].nv == 1, f"{name}: joint {j} has nv {model.joints[jid].nv}"
    # Our bodies are the links attached directly to a joint (fixed links are merged): in
    # Pinocchio, the BODY frames whose parent frame is a JOINT frame (the root link hangs on the
    # free flyer, or on the universe for a fixed base).
    body_joint = {
        fr.name: fr.parentJoint
        for fr in model.frames
        if fr.type == pin.FrameType.BODY and model.frames[fr.parentFrame].type == pin.FrameType.JOINT
    }
    if not floating:  # the root link is attached to the universe frame
        root = [fr.name for fr in model.frames if fr.type == pin.FrameType.BODY and fr.parentJoint == 0]
        body_joint.setdefault(root[0], 0)
    assert len(body_joint) == n + 1, f"{name}: {len(body_joint)} bodies vs {n} joints"

    def ours_to_pin_v(u):  # u = [ω; v; q̇ (our order)] (no base part for a fixed base)
        v = np.zeros(model.nv)
        if floating:
            v[0:3], v[3:6] = u[3:6], u[0:3]
        for k, jid in enumerate(jids):
            v[model.joints[jid].idx_v] = u[nb + k]
        return v

    def pin_to_ours_v(v):
        u = np.zeros(nv)
        if floating:
            u[0:3], u[3:6] = v[3:6], v[0:3]
        for k, jid in enumerate(jids):
            u[nb + k] = v[model.joints[jid].idx_v]
        return u

    def pin_q(p, quat_xyzw, q):
        qp = pin.neutral(model)
        if floating:
            qp[0:3], qp[3:7] = p, quat_xyzw
        for k, jid in enumerate(jids):
            jm = model.joints[jid]
            if jm.nq == 2:  # continuous joint: (cos, sin)
                qp[jm.idx_q], qp[jm.idx_q + 1] = np.cos(q[k]), np.sin(q[k])
            else:
                qp[jm.idx_q] = q[k]
        return qp

    states = []
    for _ in range(n_states):
        quat = rng.normal(size=4)
        quat /= np.linalg.norm(quat)
        lo = np.array([max(model.lowerPositionLimit[model.joints[j].idx_q], -1.5) for j in jids])
        hi = np.array([min(model.upperPositionLimit[model.joints[j].idx_q], 1.5) for j in jids])
        if not floating:  # Pinocchio's fixed root sits at the world origin
            quat = np.array([0.0, 0.0, 0.0, 1.0])
        st = {
            "base_position_m": rng.uniform(-20, 20, 3).tolist() if floating else [0.0] * 3,
            "base_quaternion_xyzw": quat.tolist(),
            "base_twist": rng.uniform(-0.5, 0.5, 6).tolist(),
            "q": rng.uniform(lo, hi).tolist(),
            "qd": rng.uniform(-1, 1, n).tolist(),
            "tau": rng.uniform(-10, 10, nv).tolist(),
            "base_acc": rng.uniform(-1, 1, 6).tolist() if floating else [0.0] * 6,
            "qdd": rng.uniform(-2, 2, n).tolist(),
            "fext": [
                {"body": str(b), "wrench": rng.uniform(-5, 5, 6).tolist()}
                for b in rng.choice(sorted(k for k, j in body_joint.items() if floating or j > 0),
                                    size=2, replace=False)
            ],
        }
        states.append(st)
    request = {"states": states, "jacobians": [{"frame": f} for f in frames]}
    proc = subprocess.run(cmd, input=json.dumps(request), capture_output=True, text=True)
    if proc.returncode != 0:
        raise SystemExit(f"{name}: smsnav dynamics failed:\n{proc.stderr}")
    results = json.loads(proc.stdout)["results"]
    # zip() would silently drop what the tool did not return
    if len(results) != len(states):
        raise SystemExit(f"{name}: {len(results)} results for {len(states)} states")

    worst = {k: 0.0 for k in ["fd", "id", "h", "bias", "jacobian", "jdot_u"]}
    for st, res in zip(states, results):
        q = pin_q(st["base_position_m"], st["base_quaternion_xyzw"], st["q"])
        u = np.concatenate([st["base_twist"] if floating else [], st["qd"]])
        v = ours_to_pin_v(u)
        tau = ours_to_pin_v(np.asarray(st["tau"]))  # same index map; halves swap to [f; n]
        fext = pin.StdVec_Force()
        for _ in range(model.njoints):
            fext.append(pin.Force.Zero())
        for e in st["fext"]:
            jid = body_joint[e["body"]]
            w = np.asarray(e["wrench"])
            fext[jid] = fext[jid] + pin.Force(w[3:6], w[0:3])
        ddq = pin.aba(model, data, q, v, tau, fext)
        ours_fd = np.concatenate([res["fd"]["base_acc"] if floating else [], res["fd"]["qdd"]])
        worst["fd"] = max(worst["fd"], rel_err(ours_fd, pin_to_ours_v(ddq)))
        a = ours_to_pin_v(np.concatenate([st["base_acc"] if floating else [], st["qdd"]]))
        tau_id = pin.rnea(model, data, q, v, a, fext)
        worst["id"] = max(worst["id"], rel_err(res["id"]["tau"], pin_to_ours_v(tau_id)))
        M = pin.crba(model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        perm = [int(np.argmax(pin_to_ours_v(np.eye(model.nv)[i]))) for i in range(model.nv)]
        P = np.zeros((nv, nv))
        for i in range(nv):
            P[perm[i], i] = 1.0  # ours = P @ pin
        worst["h"] = max(worst["h"], rel_err(res["h"], P @ M @ P.T))
        b = pin.rnea(model, data, q, v, np.zeros(model.nv))
        worst["bias"] = max(worst["bias"], rel_err(res["bias"], pin_to_ours_v(b)))
        pin.forwardKinematics(model, data, q, v, np.zeros(model.nv))
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        if [j["frame"] for j in res["jacobians"]] != list(frames):
            raise SystemExit(f"{name}: jacobians for {[j['frame'] for j in res['jacobians']]}, asked {frames}")
        for jac in res["jacobians"]:
            fid = model.getFrameId(jac["frame"])
            J = pin.getFrameJacobian(model, data, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
            J = np.vstack([J[3:6], J[0:3]]) @ P.T  # rows [ω; v], columns in our order
            worst["jacobian"] = max(worst["jacobian"], rel_err(jac["j"], J))
            acc = pin.getFrameClassicalAcceleration(model, data, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
            worst["jdot_u"] = max(worst["jdot_u"], rel_err(jac["jdot_u"], np.concatenate([acc.angular, acc.linear])))
    return worst


def main() -> int:
    ensure_venv(__file__)
    import numpy as np

    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--smsnav", required=True, help="path of the smsnav binary")
    ap.add_argument("--states", type=int, default=300, help="random states per robot")
    ap.add_argument("--seed", type=int, default=20261213)
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    passed = failed = 0
    cases = [("floating", True, [0.0, 0.0, 0.0], False), ("floating+g", True, GRAVITY, False),
             ("fixed+g", False, GRAVITY, False), ("floating+arm", True, [0.0, 0.0, 0.0], True)]
    for name, urdf, frames in robots():
        for case, floating, gravity, armature in cases:
            worst = check_robot(args.smsnav, name, urdf, frames, args.states, rng, floating, gravity,
                                armature)
            for quantity, err in worst.items():
                ok = err <= TOL  # err is finite: rel_err raised otherwise
                passed, failed = passed + ok, failed + (not ok)
                print(f"oracle {name:7s} {case:10s} {quantity:9s} max relative difference {err:.2e} "
                      f"over {args.states} states: {'ok' if ok else 'FAIL'}", flush=True)
    print(f"pinocchio oracle: {passed} checks ok, {failed} failed (tolerance {TOL:g})")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
