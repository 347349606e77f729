"""`backend=mjx`: the execution operator M(q, π) on MuJoCo MJX physics, batched over scenes.

Each scene's rollout is one `lax.while_loop` over 500 Hz control steps (dt = 2 ms, one MJX
step each), vmapped over scenes; a lane that is done is frozen (under vmap the loop runs until
every lane is). Per step:

  controller  computed torque on the observer's (nominal) model M̂, b̂, f̂:
              τ = M̂ (q̈_ref + Kp (q_ref − q) + Kd (q̇_ref − q̇)) + b̂ + f̂(q̇), clipped to the
              UR10e's effort limits;
  arm         MJX steps the *simulated* arm (masses, inertias, friction off the nominal by
              the model error) with τ − f(q̇) applied, against the scene's obstacles;
  signal      τ_meas = τ + N(0, σ²) (the sensor noise);
  observer    `blindjax.robot.observer` on (q, q̇, τ_meas) with the nominal model.

Phases: MOVE along the path (joint-space arc length, trapezoidal speed profile at a cautious
joint_speed); on detection (q_col: where the arm was then) STOP: the reference brakes along the
path and holds, which brings the arm to rest pressing on the contact, for stop_s; the W-sample
signal window ends there; RETRACT along a
straight joint-space line to the stopped edge's start; SETTLE; done. A path that completes
settles at its end. Completed edges certify their swept volumes free (`world.certified_free`).
The rollout starts at rest at path[0] (each execution is simulated afresh from its path's first
vertex, where the loop's belief says the arm stands).

Truth (evaluation only): MJX's deepest robot–obstacle contact at the detection step (or the
last one seen while moving, when the observer fired after the touch ended), the first link in
contact, and the detection delay: first true MJX contact to detection (`ExecutionTruth`'s
`detection_delay_s`; −1 without a touch or a detection).

Measured on the 2-core development CPU (shared, 2026-12-15): one control step of the whole
rollout ~7 ms at B = 2 (`python -m experiments.bench mjx step`: 308 lane-steps/s; raw `mjx.step` 286
steps/s), first call ~100 s of compilation; `experiments.run ~experiment backend=mjx
n_scenes=2 batch_size=2 loop.max_iters=3` took 5 min 15 s (contact=oracle) and 4 min 32 s
(contact=cpf), the solvability filter and compilation included. The default slots (28 boxes,
16 capsules, 12 cylinders; pipes scenes use ≤ 13 / 11 / 1) give 864 contact slots per step:
lower them, or set max_geom_pairs (MJX ranks pairs by bounding spheres, which large walls win,
so keep it well above the number of walls near the arm), where speed matters.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

import blindjax.robot as robot_lib
from blindjax import errors
from blindjax.contracts import Execution, ExecutionTruth, JointSignals
from blindjax.errors import config_error
from blindjax.robot import dynamics, params
from blindjax.robot import observer as obs
from blindjax.sim.mjx_import import mjx
from blindjax.sim.mjx_scene import (
    SceneGeoms,
    SlotCounts,
    robot_contact,
    scene_geoms,
    scene_mjmodel,
    with_scene,
)
from blindjax.world import VoxelGrid, certified_free

MOVE, STOP, RETRACT, SETTLE, DONE = range(5)


@dataclasses.dataclass(frozen=True)
class MjxConfig:
    """Physics execution settings.

    joint_speed, joint_accel: the cautious path-speed profile (rad/s, rad/s² of joint-space
      arc length), as the geometric backend's. On a detection the reference brakes along the
      path at stop_accel (UR's stopJ default, 2 rad/s²: 2.3 cm of joint travel from 0.3
      rad/s, so the arm keeps pressing into what it touched and the residual at rest is the
      contact's, not ~0 as when holding where the observer fired) and holds; stop_s after the
      detection the arm is at rest and the signal window ends. settle_s: hold at the end /
      after retracting.
    kp, kd: the controller's joint-space gains (1/s², 1/s): a 30 rad/s critically damped loop.
    noise_nm: (6,) std of the joint-torque sensor noise per sample (Nm); FACTS.md's levels.
    mass_error, inertia_error, friction_error: relative model error of the simulated arm vs
      the observer's model; each link's scale is 1 + error·u, u ~ U(−1, 1) drawn once from
      model_error_seed.
    gain, threshold: the observer's K_O and thresholds (`blindjax.robot.observer.ObserverConfig`).
    window: W, samples in `Execution.signals`.
    box_slots, capsule_slots, cylinder_slots: obstacle geom slots of the MJX model.
    max_geom_pairs: MJX broad phase: the closest pairs kept per collision function (−1: all).
    solver_iterations: MJX constraint-solver (and line-search) iterations.
    free_samples: samples per edge for the certified-free volume (as geometric n_samples).
    """

    joint_speed: float = params.JOINT_SPEED
    joint_accel: float = params.JOINT_ACCEL
    stop_s: float = 0.3
    stop_accel: float = 2.0
    settle_s: float = 0.1
    kp: float = 900.0
    kd: float = 60.0
    noise_nm: tuple[float, ...] = params.TORQUE_NOISE_NM
    mass_error: float = 0.02
    inertia_error: float = 0.1
    friction_error: float = 0.1
    model_error_seed: int = 0
    gain: tuple[float, ...] = obs.ObserverConfig().gain
    threshold: tuple[float, ...] = obs.ObserverConfig().threshold
    window: int = 64
    box_slots: int = SlotCounts().box
    capsule_slots: int = SlotCounts().capsule
    cylinder_slots: int = SlotCounts().cylinder
    max_geom_pairs: int = -1
    solver_iterations: int = 8
    free_samples: int = 4

    def __post_init__(self):
        for name in ("joint_speed", "joint_accel", "stop_accel", "kp", "kd"):
            if not getattr(self, name) > 0:
                raise config_error(name, getattr(self, name), "> 0")
        for name in ("stop_s", "settle_s", "mass_error", "inertia_error", "friction_error"):
            if not getattr(self, name) >= 0:
                raise config_error(name, getattr(self, name), ">= 0")
        for name in ("mass_error", "inertia_error", "friction_error"):
            if not getattr(self, name) < 1:
                raise config_error(name, getattr(self, name), "< 1 (scales stay positive)")
        noise = tuple(float(x) for x in np.broadcast_to(np.asarray(self.noise_nm, float), (6,)))
        if not all(np.isfinite(noise)) or min(noise) < 0:
            raise config_error("noise_nm", self.noise_nm, "finite and >= 0 on 6 joints")
        object.__setattr__(self, "noise_nm", noise)
        obs.ObserverConfig(gain=self.gain, threshold=self.threshold)  # validates them
        object.__setattr__(self, "gain", obs.ObserverConfig(gain=self.gain).gain)
        object.__setattr__(self, "threshold", obs.ObserverConfig(threshold=self.threshold).threshold)
        if self.window < 1:
            raise config_error("window", self.window, ">= 1")
        SlotCounts(self.box_slots, self.capsule_slots, self.cylinder_slots)
        if self.max_geom_pairs == 0 or self.max_geom_pairs < -1:
            raise config_error("max_geom_pairs", self.max_geom_pairs, "-1 (all) or >= 1")
        if self.solver_iterations < 1:
            raise config_error("solver_iterations", self.solver_iterations, ">= 1")
        if self.free_samples < 2:
            raise config_error("free_samples", self.free_samples, ">= 2")

    @property
    def slots(self) -> SlotCounts:
        return SlotCounts(self.box_slots, self.capsule_slots, self.cylinder_slots)

    @property
    def observer(self) -> obs.ObserverConfig:
        return obs.ObserverConfig(gain=self.gain, threshold=self.threshold)

    def model_scales(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(mass, inertia, friction) (6,) scales of the simulated arm."""
        u = np.random.default_rng(self.model_error_seed).uniform(-1.0, 1.0, (3, 6))
        errs = np.array([self.mass_error, self.inertia_error, self.friction_error])[:, None]
        return tuple(1.0 + errs * u)


@struct.dataclass(frozen=True)
class MjxWorld:
    """The MJX backend's view of B scenes: geoms, their obstacle slots (`SceneGeoms`, B
    leading)."""

    geoms: SceneGeoms


@struct.dataclass(frozen=True)
class _Carry:
    data: mjx.Data
    observer: obs.ObserverState
    phase: jax.Array
    s: jax.Array        # arc length along the current reference (path or retract line)
    sd: jax.Array       # its rate
    phase_step: jax.Array
    step: jax.Array
    hold: jax.Array     # (6,) where the arm came to rest after the stop: the retract start
    q_col: jax.Array    # (6,) where the observer fired
    edge: jax.Array     # the edge on which the observer fired (-1: none)
    reached: jax.Array
    out_len: jax.Array
    first_touch: jax.Array   # step of the first true contact (-1: none)
    contact: object          # RobotContact, the last seen while moving
    window: JointSignals     # ring buffer (W, ...)
    write: jax.Array         # next ring slot
    frozen: jax.Array        # the window is complete


def _profile(s, sd, length, speed, accel, dt):
    """One step of a rest-to-rest trapezoidal profile along [0, length]: (s, sd)."""
    brake = jnp.sqrt(2.0 * accel * jnp.maximum(length - s, 0.0))
    sd = jnp.minimum(jnp.minimum(sd + accel * dt, speed), brake + accel * dt)
    s = jnp.minimum(s + sd * dt, length)
    return s, jnp.where(s >= length, 0.0, sd)


def _along(path, cum, s):
    """q and dq/ds at arc length s of a piecewise-linear path (L, 6) with cumulative lengths
    cum (L,) (padding vertices repeat the last, so their segments have zero length)."""
    i = jnp.clip(jnp.searchsorted(cum, s, side="right") - 1, 0, path.shape[0] - 2)
    seg = cum[i + 1] - cum[i]
    u = jnp.where(seg > 0, (s - cum[i]) / jnp.maximum(seg, 1e-12), 1.0)
    tangent = (path[i + 1] - path[i]) / jnp.maximum(seg, 1e-12)
    return path[i] + jnp.clip(u, 0.0, 1.0) * (path[i + 1] - path[i]), \
        jnp.where(seg > 0, tangent, 0.0), i


def make_rollout(grid: VoxelGrid, robot: robot_lib.Robot, config: MjxConfig, scene_model,
                 layout, nominal: dynamics.ArmDynamics, truth_friction: dynamics.ArmDynamics):
    """`rollout(path (L, 6), n_vertices, geoms (one scene), key, max_steps) -> Execution`."""
    dt = config.observer.dt
    ocfg = config.observer
    w = config.window
    noise = jnp.asarray(config.noise_nm, jnp.float32)
    effort = jnp.asarray(params.EFFORT, jnp.float32)
    stop_n = int(round(config.stop_s / dt))
    settle_n = max(1, int(round(config.settle_s / dt)))
    v, a = config.joint_speed, config.joint_accel

    def rollout(path, n_vertices, geoms, key, max_steps):
        model = with_scene(scene_model, layout, geoms)
        n_vertices = jnp.maximum(n_vertices, 1)
        n_edges = path.shape[0] - 1
        valid = jnp.arange(n_edges) < n_vertices - 1
        seg = jnp.where(valid, jnp.linalg.norm(path[1:] - path[:-1], axis=-1), 0.0)
        cum = jnp.concatenate([jnp.zeros(1), jnp.cumsum(seg)])
        length = cum[-1]
        data = mjx.make_data(model).replace(qpos=path[0], qvel=jnp.zeros(6))
        data = mjx.forward(model, data)
        zero6 = jnp.zeros((6,), jnp.float32)
        empty = JointSignals(t=jnp.zeros((w,)), q=jnp.zeros((w, 6)), qd=jnp.zeros((w, 6)),
                             tau=jnp.zeros((w, 6)), residual=jnp.zeros((w, 6)))
        carry = _Carry(
            data=data, observer=obs.observer_init(nominal, path[0], zero6),
            phase=jnp.int32(MOVE), s=jnp.float32(0.0), sd=jnp.float32(0.0),
            phase_step=jnp.int32(0), step=jnp.int32(0), hold=path[0], q_col=path[0],
            edge=jnp.int32(-1),
            reached=jnp.bool_(False), out_len=jnp.float32(0.0), first_touch=jnp.int32(-1),
            contact=robot_contact(layout, data), window=empty, write=jnp.int32(0),
            frozen=jnp.bool_(False))

        def reference(c):
            q_move, t_move, i_move = _along(path, cum, c.s)
            target = path[jnp.maximum(c.edge, 0)]
            back = target - c.hold
            back_len = jnp.linalg.norm(back)
            u = back / jnp.maximum(back_len, 1e-9)
            q_ret = c.hold + jnp.minimum(c.s, back_len) * u
            on_path = (c.phase == MOVE) | (c.phase == STOP)
            q_ref = jnp.select([on_path, c.phase == RETRACT], [q_move, q_ret],
                               jnp.where(c.edge >= 0, target, path[n_vertices - 1]))
            qd_ref = jnp.select([on_path, c.phase == RETRACT], [t_move * c.sd, u * c.sd], zero6)
            return q_ref, qd_ref, i_move, back_len

        def body(c: _Carry):
            d = c.data
            q, qd = d.qpos, d.qvel
            terms = dynamics.arm_terms(nominal, q, qd)
            q_ref, qd_ref, i_move, back_len = reference(c)
            acc = config.kp * (q_ref - q) + config.kd * (qd_ref - qd)
            tau = jnp.clip(terms.mass @ acc + terms.bias + terms.friction, -effort, effort)
            k = jax.random.fold_in(key, c.step)
            tau_meas = tau + noise * jax.random.normal(k, (6,))
            ob = obs.observer_update(ocfg, c.observer, terms, qd, tau_meas)
            ring = c.write % w
            win = jax.tree.map(
                lambda buf, x: jnp.where(c.frozen, buf, buf.at[ring].set(x)), c.window,
                JointSignals(t=c.step * dt, q=q, qd=qd, tau=tau_meas, residual=ob.residual))
            write = jnp.where(c.frozen, c.write, c.write + 1)
            # the arm (what MJX reports touching is the state before this step's integration)
            d = d.replace(qfrc_applied=tau - dynamics.friction(truth_friction, qd))
            d = mjx.step(model, d)
            touch = robot_contact(layout, d)
            moving = c.phase == MOVE
            first_touch = jnp.where((c.first_touch < 0) & touch.touching & moving, c.step,
                                    c.first_touch)
            contact = jax.tree.map(lambda new, old: jnp.where(touch.touching & moving, new, old),
                                   touch, c.contact)
            # phase transitions
            fire = moving & ob.detected
            s_move, sd_move = _profile(c.s, c.sd, length, v, a, dt)
            s_back, sd_back = _profile(c.s, c.sd, back_len, v, a, dt)
            phase, s, sd, ps = c.phase, c.s, c.sd, c.phase_step + 1
            hold, edge, reached, out_len = c.hold, c.edge, c.reached, c.out_len
            move_done = moving & ~fire & (c.s >= length)
            # MOVE
            s = jnp.where(moving, s_move, s)
            sd = jnp.where(moving, sd_move, sd)
            # MOVE -> STOP on detection; MOVE -> SETTLE at the path's end
            phase = jnp.where(fire, STOP, jnp.where(move_done, SETTLE, phase))
            q_col = jnp.where(fire, q, c.q_col)
            edge = jnp.where(fire, jnp.minimum(i_move, n_vertices - 2), edge)
            out_len = jnp.where(move_done, c.s, out_len)
            reached = reached | move_done
            # STOP: brake along the path at stop_accel, then hold until stop_s has passed
            stopping = c.phase == STOP
            sd_brake = jnp.maximum(c.sd - config.stop_accel * dt, 0.0)
            s = jnp.where(stopping, jnp.minimum(c.s + sd_brake * dt, length), s)
            sd = jnp.where(stopping, sd_brake, sd)
            # STOP -> RETRACT once at rest (the window ends here)
            stop_done = stopping & (c.phase_step >= stop_n)
            out_len = jnp.where(stop_done, c.s, out_len)
            frozen = c.frozen | stop_done
            hold = jnp.where(stop_done, q, hold)  # retract from where the arm came to rest
            phase = jnp.where(stop_done, RETRACT, phase)
            # RETRACT
            ret = c.phase == RETRACT
            s = jnp.where(ret, s_back, jnp.where(stop_done | move_done, 0.0, s))
            sd = jnp.where(ret, sd_back, jnp.where(stop_done | move_done, 0.0, sd))
            ret_done = ret & (c.s >= back_len)
            phase = jnp.where(ret_done, SETTLE, phase)
            # SETTLE -> DONE
            settle_done = (c.phase == SETTLE) & (c.phase_step >= settle_n)
            phase = jnp.where(settle_done, DONE, phase)
            frozen = frozen | settle_done
            ps = jnp.where(phase != c.phase, 0, ps)
            new = _Carry(
                data=d, observer=ob, phase=phase, s=s, sd=sd, phase_step=ps, step=c.step + 1,
                hold=hold, q_col=q_col, edge=edge, reached=reached, out_len=out_len,
                first_touch=first_touch,
                contact=contact, window=win, write=write, frozen=frozen)
            # a finished lane stays as it is
            return jax.tree.map(lambda n, o: jnp.where(c.phase == DONE, o, n), new, c)

        def cond(c):
            return (c.phase != DONE) & (c.step < max_steps)

        c = jax.lax.while_loop(cond, body, carry)
        contact = c.edge >= 0
        finished = c.phase == DONE
        failed = jnp.where(contact, c.edge, -1).astype(jnp.int32)
        # edges completed: all of them, the ones before the stopped edge, or (budget spent)
        # the ones whose end the reference passed
        passed = jnp.sum((cum[1:] <= c.s + 1e-6) & valid).astype(jnp.int32)
        n_done = jnp.where(contact, c.edge, jnp.where(c.reached, n_vertices - 1, passed))
        n_done = n_done.astype(jnp.int32)
        back = jnp.where(contact, jnp.linalg.norm(path[jnp.maximum(c.edge, 0)] - c.hold), 0.0)
        order = (c.write + jnp.arange(w)) % w
        window = jax.tree.map(lambda x: x[order], c.window)
        det = c.observer.detect_step
        delay = jnp.where(contact & (c.first_touch >= 0), (det - c.first_touch) * dt, -1.0)
        truth = ExecutionTruth(contact_point=c.contact.point, contact_link=c.contact.link,
                               first_link=c.contact.first_link,
                               detection_delay_s=delay.astype(jnp.float32))
        free = certified_free(grid, robot, path, n_done, config.free_samples)
        q_end = jnp.where(contact, path[jnp.maximum(c.edge, 0)],
                          path[jnp.clip(n_done, 0, n_vertices - 1)])
        out = jnp.where(contact | c.reached, c.out_len, c.s)
        return Execution(
            reached=c.reached & finished & ~contact, contact=contact, n_done=n_done,
            failed_edge=failed, q_col=c.q_col, q_end=q_end, exec_s=c.step * dt,
            path_length=out + back, free=free, signals=window, truth=truth)

    return rollout


def check_inputs(paths, n_vertices, keys, dof: int = 6) -> None:
    """Raise ValueError naming the value for wrong shapes or non-finite paths."""
    shape = tuple(np.shape(paths))
    if len(shape) != 3 or shape[-1] != dof or shape[1] < 2:
        raise ValueError(f"paths must have shape (B, L >= 2, {dof}), got {shape}")
    errors.check_finite("paths", paths)
    nv = np.asarray(n_vertices)
    if nv.shape != (shape[0],):
        raise ValueError(f"n_vertices must have shape ({shape[0]},), got {nv.shape}")
    if np.any((nv < 0) | (nv > shape[1])):  # 0 or 1: no edge (a lane without a plan)
        raise ValueError(f"n_vertices must lie in [0, {shape[1]}], got {nv.tolist()}")
    if tuple(np.shape(keys))[:1] != (shape[0],):
        raise ValueError(f"keys must have shape ({shape[0]},), got {np.shape(keys)}")


class MjxBackend:
    """`backend=mjx`: MJX physics, a computed-torque controller, the momentum observer."""

    name = "mjx"
    iteration_overhead_s = 0.0  # the record's exec_s is the simulated time of everything
    records_signals = True

    def __init__(self, grid: VoxelGrid, robot: robot_lib.Robot, config: MjxConfig = MjxConfig()):
        self.grid, self.robot, self.config = grid, robot, config
        mass, inertia, fric = config.model_scales()
        self.scene_model, self.layout = scene_mjmodel(
            robot, config.slots, mass_scale=mass, inertia_scale=inertia,
            timestep=config.observer.dt, solver_iterations=config.solver_iterations,
            max_geom_pairs=config.max_geom_pairs)
        self.nominal = dynamics.arm_dynamics(robot, timestep=config.observer.dt)
        self.truth_friction = dynamics.arm_dynamics(robot, friction_scale=fric)
        rollout = make_rollout(grid, robot, config, mjx.put_model(self.scene_model),
                               self.layout, self.nominal, self.truth_friction)
        self._execute = jax.jit(jax.vmap(rollout, in_axes=(0, 0, 0, 0, None)))

    def world_of(self, scenes) -> MjxWorld:
        return MjxWorld(geoms=scene_geoms(scenes.primitives, self.config.slots,
                                          getattr(scenes, "domain", "")))

    def max_steps(self, paths, n_vertices) -> int:
        """A step budget that every lane's rollout fits: the longest path out, the longest
        edge back, stop and settle, with 25 % to spare (the controller lags its reference)."""
        cfg = self.config
        p = np.asarray(paths, np.float64)
        seg = np.linalg.norm(np.diff(p, axis=1), axis=-1)
        seg *= np.arange(seg.shape[1])[None] < (np.asarray(n_vertices)[:, None] - 1)
        out = seg.sum(1).max(initial=0.0)
        back = seg.max(initial=0.0) + 0.05
        t = (out + back) / cfg.joint_speed + 2 * cfg.joint_speed / cfg.joint_accel \
            + cfg.stop_s + 2 * cfg.settle_s
        return int(np.ceil(1.25 * t / cfg.observer.dt)) + 64

    def __call__(self, paths, n_vertices, world: MjxWorld, keys) -> Execution:
        check_inputs(paths, n_vertices, keys)
        b = np.shape(paths)[0]
        if world.geoms.pos.shape[0] != b:
            raise ValueError(f"world holds {world.geoms.pos.shape[0]} scenes, paths {b}")
        steps = self.max_steps(paths, n_vertices)
        ex = self._execute(jnp.asarray(paths, jnp.float32), jnp.asarray(n_vertices, jnp.int32),
                           world.geoms, keys, jnp.int32(steps))
        bad = ~np.isfinite(np.asarray(ex.signals.tau)).all(axis=(1, 2))
        if bad.any():
            raise ValueError(f"non-finite joint torques in scenes {np.flatnonzero(bad).tolist()} "
                             "(the simulation diverged)")
        return ex


__all__ = ["MjxBackend", "MjxConfig", "MjxWorld", "make_rollout"]
