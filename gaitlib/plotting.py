"""Pictures of a gait or a transition plan: the time histories the constraints of (26) act on, and a stick figure.

:func:`plot_plan` draws, over the steps of a plan (or of a gait's orbit), the desired speed v_d (11) and the hip
speed z2 (12), the torques u of (17) (one per joint: 5, or 6 with a torso), the zero-moment point and the friction
ratio of the stance foot with the limits (D4)-(D5), and the swing foot's clearance against h(tau) of docs/design.md
section 4. The curves are the plan as the model's own full-order closed loop runs it (:func:`gaitlib.simulate` from
the plan's post-impact state, which stays on PZ and so reproduces the reduced prediction); a MuJoCo
:class:`~gaitlib.mujoco.Replay` may be drawn over them.

:func:`animate` writes a stick-figure animation (GIF with Pillow; MP4 with ffmpeg: imageio-ffmpeg's) of the model's
prediction and, beside it, the MuJoCo replay. Needs matplotlib (extra ``figures`` or ``mujoco``).
"""

from __future__ import annotations

import functools
import logging
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import casadi as ca
import numpy as np

from .dynamics.model import chain_kinematics, symbolic_model
from .errors import InvalidInputError
from .parameters import BipedParams
from .runs import predictions_of
from .settings import GaitSettings
from .simulation.closed_loop import StepCommand, simulate

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["PlanTrace", "plan_trace", "plot_plan", "animate"]

log = logging.getLogger(__name__)

ANIMATE_PROGRESS_LINES = 10  # animate logs its progress this many times (a line per batch of frames)

RECORD_DT = 0.004  # [s] sampling of the model's closed loop for the pictures
#: The model's points drawn as the stick figure, in chain order (stance toe ... swing toe).
_CHAIN = ("stance_toe", "stance_heel", "stance_ankle", "stance_knee", "hip", "swing_knee", "swing_ankle",
          "swing_heel", "swing_toe")


@dataclass(frozen=True)
class PlanTrace:
    """The model's closed loop of a plan or gait, sampled for drawing (absolute time, per sample).

    Attributes:
        t: time [s]; u: torques (n, nq) [N m] (nq = 5, or 6 with a torso); v_d, z2: desired and hip speed [m/s];
        zmp: centre of pressure x relative to the stance sole mid-point, moment / Fy [m];
        friction: |Fx| / Fy of the stance foot [-]; clearance: min(toe, heel) height of the swing foot [m];
        required: h(tau) = h_max sin(pi tau) [m]; step_index: step of every sample; impact_times [s];
        points: world (x, y) of the stick figure's points (n, 9, 2) [m]; roles: the role of every step;
        foot_length, mu: the robot's [m], [-]; torso_top: world (x, y) of the torso's top (n, 2) [m], None for a
        robot without a torso.
    """

    t: np.ndarray
    u: np.ndarray
    v_d: np.ndarray
    z2: np.ndarray
    zmp: np.ndarray
    friction: np.ndarray
    clearance: np.ndarray
    required: np.ndarray
    step_index: np.ndarray
    impact_times: np.ndarray
    points: np.ndarray
    roles: tuple[str, ...]
    foot_length: float
    mu: float
    torso_top: np.ndarray | None = None


def plan_trace(plan_or_gait: Any, steps: int | None = None, *, settings: GaitSettings | None = None) -> PlanTrace:
    """Run the model's closed loop (17) through a plan's steps (default: its N + 2) or a gait's orbit (default 3
    steps) and sample what :func:`plot_plan` draws.

    Raises:
        InvalidInputError: not a plan or a gait, a bad ``steps``, or a step the model cannot complete.
    """
    n_default = len(plan_or_gait.steps) if hasattr(plan_or_gait, "steps") else 3
    preds, params, q0, dq0 = predictions_of(plan_or_gait, n_default if steps is None else steps)
    h_max = (settings or getattr(plan_or_gait, "settings", None) or GaitSettings()).clearance
    commands = [StepCommand(p.surface, p.v_d) for p in preds]
    sim = simulate(commands, q0, dq0, epsilon=preds[0].epsilon, params=params, record_dt=RECORD_DT,
                   rtol=1e-8, atol=1e-8, max_contact_violation=None, clearance=h_max)
    if not sim.completed:
        raise InvalidInputError(f"the model's closed loop cannot run this plan: {sim.reason}")
    model = symbolic_model(params)
    index = model.point_index  # column of each named point in ``model.points``
    names = sorted(index, key=index.get)  # type: ignore[arg-type]
    P = np.array(model.points.map(len(sim.t))(sim.q.T)).reshape(2, len(sim.t), len(names))  # [xy, sample, point]
    P = np.transpose(P, (1, 2, 0))  # (n, points, xy) in each step's stance frame
    # world frame: step k's stance sole is where step k-1's swing sole landed
    offsets = np.concatenate([[0.0], np.cumsum(sim.step_lengths[:-1])])
    P[:, :, 0] += offsets[sim.step_index][:, None]
    chain = P[:, [names.index(n) for n in _CHAIN], :]
    Fy = sim.lam[:, 1]
    with np.errstate(divide="ignore", invalid="ignore"):
        zmp = np.where(Fy > 0.0, sim.lam[:, 2] / Fy, np.nan)
        friction = np.where(Fy > 0.0, np.abs(sim.lam[:, 0]) / Fy, np.nan)
    torso_top = None
    if params.has_torso:  # the torso's top, from the chain's kinematics with the stance sole at the origin, foot flat
        top = np.array(_torso_top_function(params).map(len(sim.t))(sim.q.T)).T  # (n, 2)
        torso_top = top + np.column_stack([offsets[sim.step_index], np.zeros(len(sim.t))])
    heights = np.minimum(P[:, names.index("swing_toe"), 1], P[:, names.index("swing_heel"), 1])
    tau = np.clip(sim.tau, 0.0, 1.0)
    return PlanTrace(t=sim.t, u=sim.u, v_d=sim.v_d, z2=sim.z2, zmp=zmp, friction=friction, clearance=heights,
                     required=h_max * np.sin(np.pi * tau), step_index=sim.step_index,
                     impact_times=sim.impact_times, points=chain, roles=tuple(p.role for p in preds),
                     foot_length=params.foot_length, mu=params.mu, torso_top=torso_top)


@functools.lru_cache(maxsize=8)
def _torso_top_function(params: BipedParams) -> ca.Function:
    """q -> (x, y) of the torso's top in the pinned frame (the floating base at the stance sole, th0 = 0)."""
    q = ca.SX.sym("q", params.nq)
    _, points = chain_kinematics(params, ca.vertcat(0.0, 0.0, 0.0, q))
    return ca.Function("torso_top", [q], [points["torso_top"]])


def _title(plan_or_gait: Any) -> str:
    if hasattr(plan_or_gait, "v1"):
        return (f"{plan_or_gait.method} plan {plan_or_gait.v1:.2f} -> {plan_or_gait.v2:.2f} m/s, "
                f"N = {plan_or_gait.n_transition_steps}, J2 = {plan_or_gait.J2:.4f}"
                f"{'' if plan_or_gait.ok else ' (constraints violated)'}")
    return f"optimal gait at {plan_or_gait.speed:.2f} m/s"


def plot_plan(plan_or_gait: Any, path: str | Path | None = None, *, steps: int | None = None,
              replay: Any = None) -> Figure:
    """Draw v_d and the hip speed, the torques, the ZMP, the friction ratio and the swing-foot clearance.

    Args:
        plan_or_gait: a :class:`~gaitlib.TransitionPlan` or a gait (``GaitSolution``, ``StoredGait``).
        path: write the figure there (format from the suffix, e.g. .png, .pdf) if given.
        steps: steps to draw (default: a plan's N + 2, 3 of a gait's orbit).
        replay: a :class:`~gaitlib.mujoco.Replay` of the same plan to draw over the model (dotted).

    Returns:
        The matplotlib Figure.
    """
    import matplotlib

    if path is not None:
        matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    t0 = time.perf_counter()
    tr = plan_trace(plan_or_gait, steps)
    fig, axes = plt.subplots(5, 1, figsize=(10, 11), sharex=True, constrained_layout=True)
    ax_v, ax_u, ax_z, ax_f, ax_c = axes
    half = 0.5 * tr.foot_length
    ax_v.plot(tr.t, tr.v_d, "k--", lw=1.2, label="$v_d$ (command)")
    ax_v.plot(tr.t, tr.z2, "C0", lw=2.4, alpha=0.7, label="$z_2$ hip speed (model)")
    n_u = tr.u.shape[1]  # one torque per pinned coordinate (B = I)
    colors = [f"C{i}" for i in range(n_u)]
    for i in range(n_u):
        ax_u.plot(tr.t, tr.u[:, i], color=colors[i], lw=1.3, label=f"$u_{i + 1}$")
    ax_z.plot(tr.t, tr.zmp * 100.0, "C0", lw=2.4, alpha=0.7, label="ZMP (model)")
    for y, name, va in ((half, "toe", "top"), (-half, "heel", "bottom")):
        ax_z.axhline(y * 100.0, color="r", ls=":", lw=1.2)
        ax_z.text(tr.t[0], y * 100.0 * 0.97, f" {name} (D5)", va=va, ha="left", color="r", fontsize=8)
    ax_f.plot(tr.t, tr.friction, "C0", lw=2.4, alpha=0.7, label="|$F_x$| / $F_y$ (model)")
    ax_f.axhline(tr.mu, color="r", ls=":", lw=1.2, label=f"$\\mu$ = {tr.mu:g} (D4)")
    ax_c.plot(tr.t, tr.clearance * 1000.0, "C0", lw=2.0, label="swing foot min(toe, heel) height")
    ax_c.plot(tr.t, tr.required * 1000.0, "r:", lw=1.2, label="required $h(\\tau)$")
    if replay is not None:
        rt = replay.t
        ax_v.plot(rt, replay.z2, "C1", lw=1.0, ls=(0, (2, 1)), label="$z_2$ MuJoCo")
        Fy = replay.lam[:, 1]
        ok = Fy > 0.05 * np.max(np.abs(Fy))
        with np.errstate(divide="ignore", invalid="ignore"):
            ax_z.plot(rt, np.where(ok, replay.lam[:, 2] / Fy, np.nan) * 100.0, "C1", lw=0.9, ls=(0, (2, 1)),
                      label="ZMP MuJoCo")
            ax_f.plot(rt, np.where(ok, np.abs(replay.lam[:, 0]) / Fy, np.nan), "C1", lw=0.9, ls=(0, (2, 1)),
                      label="MuJoCo")
        for i in range(min(n_u, replay.u.shape[1])):
            ax_u.plot(rt, replay.u[:, i], color=colors[i], lw=0.8, ls=(0, (2, 1)))
        ax_u.plot([], [], "k", lw=0.8, ls=(0, (2, 1)), label="MuJoCo")
    for ax in axes:
        for ti in tr.impact_times:
            ax.axvline(ti, color="0.75", lw=0.8, zorder=0)
        ax.grid(True, alpha=0.3)
    starts = np.concatenate([[tr.t[0]], tr.impact_times])
    for k, role in enumerate(tr.roles):
        if k + 1 < len(starts):
            mid = 0.5 * (starts[k] + starts[k + 1])
            ax_v.text(mid, 1.02, role.replace("_", " "), transform=ax_v.get_xaxis_transform(), ha="center",
                      va="bottom", fontsize=8, color="0.3")
    ax_v.set_ylabel("speed [m/s]")
    ax_u.set_ylabel("torque [N m]")
    ax_z.set_ylabel("ZMP x [cm]\n(from sole mid-point)")
    ax_z.set_ylim(-half * 130.0, half * 130.0)
    ax_f.set_ylabel("friction ratio [-]")
    ax_f.set_ylim(0.0, 1.2 * tr.mu)
    ax_c.set_ylabel("height [mm]")
    ax_c.set_xlabel("time [s] (grey lines: impacts)")
    for ax in (ax_u, ax_c):  # room for the legend above the curves
        lo, hi = ax.get_ylim()
        ax.set_ylim(lo, hi + 0.3 * (hi - lo))
    ax_v.legend(loc="lower right", fontsize=8, ncol=3)
    ax_u.legend(loc="upper right", fontsize=8, ncol=6)
    ax_z.legend(loc="upper right", fontsize=8, ncol=2)
    ax_f.legend(loc="upper right", fontsize=8, ncol=3)
    ax_c.legend(loc="upper right", fontsize=8, ncol=2)
    fig.suptitle(_title(plan_or_gait), fontsize=11)
    if path is not None:
        fig.savefig(path, dpi=110)
    log.info("plotted %s in %.2f s", _title(plan_or_gait), time.perf_counter() - t0)
    return fig


def _frames(t: np.ndarray, fps: float) -> np.ndarray:
    """Sample indices, one per video frame."""
    grid = np.arange(t[0], t[-1], 1.0 / fps)
    return np.minimum(np.searchsorted(t, grid), len(t) - 1)


def _find_ffmpeg() -> bool:
    """Whether matplotlib can run ffmpeg: the one on the PATH (or set in ``animation.ffmpeg_path``), else the
    binary the imageio-ffmpeg package ships (then set as matplotlib's ``animation.ffmpeg_path``)."""
    import matplotlib
    from matplotlib import animation

    if animation.writers.is_available("ffmpeg"):
        return True
    try:
        import imageio_ffmpeg
    except ImportError:
        return False
    try:
        matplotlib.rcParams["animation.ffmpeg_path"] = imageio_ffmpeg.get_ffmpeg_exe()
    except RuntimeError:  # the package is there without a binary for this platform
        return False
    return bool(animation.writers.is_available("ffmpeg"))


def animate(plan_or_gait: Any, path: str | Path, *, steps: int | None = None, replay: Any = None,
            fps: float = 25.0, speed: float = 1.0) -> Path:
    """Write a stick-figure animation of the model's prediction and, beside it, the MuJoCo replay.

    Args:
        plan_or_gait: a plan or a gait.
        path: output file; ``.gif`` (Pillow) or ``.mp4`` (H.264; ffmpeg from the PATH or imageio-ffmpeg).
        steps: steps to show (default: a plan's N + 2, 3 of a gait's orbit).
        replay: a :class:`~gaitlib.mujoco.Replay` of the same steps; ``None`` draws the model alone.
        fps: frames per second of the file; speed: playback speed (1 = real time).

    Returns:
        The path written.

    Raises:
        InvalidInputError: an unknown suffix, or MP4 without ffmpeg.
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    from matplotlib import animation

    out = Path(path)
    suffix = out.suffix.lower()
    if suffix == ".gif":
        writer: Any = animation.PillowWriter(fps=round(fps))
    elif suffix == ".mp4":
        if not _find_ffmpeg():
            raise InvalidInputError(f"writing {out.name} needs ffmpeg (on the PATH, or the imageio-ffmpeg package of "
                                    "the [mujoco] extra); write a .gif instead")
        writer = animation.FFMpegWriter(fps=round(fps), codec="libx264", extra_args=["-pix_fmt", "yuv420p"])
    else:
        raise InvalidInputError(f"animation file must end in .gif or .mp4, got {out.name!r}")
    tr = plan_trace(plan_or_gait, steps)
    model_points = tr.points if tr.torso_top is None else np.concatenate([tr.points, tr.torso_top[:, None, :]], axis=1)
    panels: list[tuple[str, np.ndarray, np.ndarray]] = [("model: full-order closed loop (17)", tr.t, model_points)]
    if replay is not None:
        from .mujoco.mjcf import SITE_NAMES

        idx = [SITE_NAMES.index(n) for n in _CHAIN]
        panels.append(("MuJoCo replay", replay.t, replay.points[:, idx, :]))
    fig, axes = plt.subplots(1, len(panels), figsize=(4.5 * len(panels), 3.8), squeeze=False, dpi=80)
    fig.subplots_adjust(left=0.1, right=0.97, bottom=0.14, top=0.9, wspace=0.25)
    lines, frames = [], []
    t_end = min(p[1][-1] for p in panels)
    for ax, (title, t, pts) in zip(axes[0], panels, strict=True):
        keep = t <= t_end
        frames.append((t[keep], pts[keep]))
        ax.set_title(title, fontsize=10)
        ax.set_aspect("equal")
        ax.axhline(0.0, color="0.4", lw=1.0)
        ax.set_xlabel("x [m]")
        ax.set_ylabel("height [m]")
        (line,) = ax.plot([], [], "o-", color="C0", lw=2.5, ms=3)
        (swing,) = ax.plot([], [], "o-", color="C3", lw=2.5, ms=3)
        (torso,) = ax.plot([], [], "o-", color="C0", lw=3.5, ms=3)
        text = ax.text(0.02, 0.95, "", transform=ax.transAxes, fontsize=9, va="top")
        lines.append((ax, line, swing, torso, text))
    y_top = max(1.0, 1.05 * float(np.max(model_points[:, :, 1])))  # room for a torso
    t_ref = frames[0][0]
    sel_ref = _frames(t_ref, fps / speed)

    def draw(i: int) -> list[Any]:
        artists: list[Any] = []
        ti = t_ref[sel_ref[i]]
        for (ax, line, swing, torso, text), (t, pts) in zip(lines, frames, strict=True):
            j = min(int(np.searchsorted(t, ti)), len(t) - 1)
            p = pts[j]
            line.set_data(p[:5, 0], p[:5, 1])  # stance toe, heel, ankle, knee, hip
            swing.set_data(p[4:9, 0], p[4:9, 1])  # hip, swing knee, ankle, heel, toe
            if len(p) > len(_CHAIN):  # a torso: hip to its top
                torso.set_data(p[[4, len(_CHAIN)], 0], p[[4, len(_CHAIN)], 1])
            hip_x = p[4, 0]
            ax.set_xlim(hip_x - 0.6, hip_x + 0.6)
            ax.set_ylim(-0.05, y_top)
            text.set_text(f"t = {t[j]:.2f} s")
            artists += [line, swing, torso, text]
        return artists

    anim = animation.FuncAnimation(fig, draw, frames=len(sel_ref), blit=False)
    n_frames, t0 = len(sel_ref), time.perf_counter()
    batch = max(1, -(-n_frames // ANIMATE_PROGRESS_LINES))  # frames per progress line

    def progress(i: int, n: int | None) -> None:  # matplotlib calls it before each frame it writes, i from 0
        if (i + 1) % batch == 0 or i + 1 == n_frames:
            log.info("animate: frame %d of %d written to %s; %.1f s", i + 1, n_frames, out.name,
                     time.perf_counter() - t0)

    log.info("animate: writing %d frames (%.1f s of motion at %g fps) to %s", n_frames, t_ref[sel_ref[-1]], fps, out)
    anim.save(str(out), writer=writer, progress_callback=progress)
    plt.close(fig)
    log.info("wrote %s (%d frames)", out, len(sel_ref))
    return out
