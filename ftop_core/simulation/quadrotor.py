"""Quadrotor rigid body, motor saturation and the geometric tracking controller, batched.

The paper's vehicle (shared/reference/experiment-setup.md): mass 1.216 kg, inertia
diag(0.03356, 0.03356, 0.06782) kg m^2, arm 0.35 m, per-motor thrust clipped to
[0.149, 6.56] N (4 x 6.56 N = 2.2 m g), tilt limit 60 deg. Frames: world ENU (x east, y north,
z up), gravity along -z; body frame FLU with the thrust along body +z.

Dynamics (Eq. 3-4 plus the rotational dynamics)::

    p' = v,   v' = (f / m) R e3 - g e3,   R' = R hat(w),   J w' = M - w x J w

Controller: Lee, Leok, McClamroch 2010 (geometric tracking on SE(3)), with the reference's
gains expressed as accelerations::

    r_acc = a_d - K_d e_v - K_p e_p + g e3          (desired specific thrust vector)
    b3_d = r_acc / |r_acc| (tilted at most 60 deg),  f = m r_acc . (R e3)
    R_d = [b2_d x b3_d, b2_d, b3_d],  b2_d = b3_d x b1_c / |.|,  b1_c = (1, 0, 0) (yaw 0)
    w_d from the jerk feed-forward (differential flatness, Mellinger & Kumar 2011)
    e_R = vee(R_d^T R - R^T R_d) / 2,  e_w = w - R^T R_d w_d
    M = J (-k_R e_R - k_w e_w) + w x J w

Motor mixing: X configuration (motors at +-45 deg and +-135 deg from the body x axis, arm
0.35 m, so a roll/pitch lever of 0.35 / sqrt(2) m), yaw moment ``c_tau * f_i`` with alternating
spin. Every motor force is limited to [0.149, 6.56] N and the forces *actually produced* drive
the body (real saturation). How a wrench the motors cannot give is cut down is the allocation
(:meth:`QuadrotorBatch.allocate`): by default roll/pitch first, then collective thrust, then
yaw, as autopilot mixers do; plain per-motor clipping (``allocation="clip"``) lets the yaw
demand, which needs 15x more differential thrust per N m than roll, eat the roll/pitch
authority in a hard corner, and the vehicle tumbles even at 10 m/s on the baselines' velocity
jumps. The collective thrust is also clipped to [0.05, 2.2] m g before mixing, as the authors'
code does.

Integration: fixed step ``dt`` (default 2 ms), semi-implicit Euler with the exact rotation
update ``R <- R exp(hat(w dt))``, controller evaluated at every step (zero-order hold). The
step is justified in tests/test_quadrotor.py: a 10x smaller step changes an aggressive
baseline corner at 16 m/s by millimetres.

Everything is vectorised over a batch of B independent flights (arrays of leading size B).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

__all__ = [
    "QuadrotorParams",
    "ControllerGains",
    "FTOP_GAINS",
    "BASELINE_GAINS",
    "PAPER_QUADROTOR",
    "QuadrotorBatch",
    "mixer_matrix",
]


@dataclass(frozen=True)
class QuadrotorParams:
    """Physical parameters (SI units).

    Attributes:
        mass: kg.
        gravity: m/s^2.
        inertia: (3,) principal moments of inertia, kg m^2.
        arm: distance from the centre to each motor, m.
        motor_min, motor_max: per-motor thrust limits, N.
        thrust_min_factor, thrust_max_factor: collective thrust limits in units of m g.
        max_tilt: largest commanded tilt of the thrust axis from vertical, rad.
        yaw_coefficient: drag torque per newton of thrust, m (not in the paper; a typical
            value for a 9-inch propeller; yaw is held at 0 so it hardly matters).
    """

    mass: float = 1.216
    gravity: float = 9.81
    inertia: tuple[float, float, float] = (0.03356, 0.03356, 0.06782)
    arm: float = 0.35
    motor_min: float = 0.149
    motor_max: float = 6.56
    thrust_min_factor: float = 0.05
    thrust_max_factor: float = 2.2
    max_tilt: float = math.radians(60.0)
    yaw_coefficient: float = 0.016


@dataclass(frozen=True)
class ControllerGains:
    """Gains of the geometric controller (position/velocity gains as accelerations)."""

    k_p: tuple[float, float, float]
    k_d: tuple[float, float, float]
    k_r: float = 250.0
    k_w: float = 20.0


PAPER_QUADROTOR = QuadrotorParams()
FTOP_GAINS = ControllerGains(k_p=(1.0, 1.0, 3.0), k_d=(2.0, 2.0, 3.0))
BASELINE_GAINS = ControllerGains(k_p=(1.1, 1.1, 3.3), k_d=(3.0, 3.0, 4.5))


def mixer_matrix(params: QuadrotorParams = PAPER_QUADROTOR) -> np.ndarray:
    """4x4 matrix A with ``[f, M_x, M_y, M_z] = A @ motor_forces`` (X configuration).

    Motors 0..3 at body angles 45, 135, 225, 315 deg (front-left is 45 deg in FLU), spinning
    CCW, CW, CCW, CW; a CCW rotor's drag torque on the body is -c_tau f about +z.
    """
    angles = np.radians([45.0, 135.0, 225.0, 315.0])
    x = params.arm * np.cos(angles)
    y = params.arm * np.sin(angles)
    spin = np.array([-1.0, 1.0, -1.0, 1.0]) * params.yaw_coefficient
    return np.vstack([np.ones(4), y, -x, spin])


def _hat_apply(w: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Row-wise cross product w x u of (B, 3) arrays (cheaper than np.cross for small B)."""
    return np.stack(
        (
            w[:, 1] * u[:, 2] - w[:, 2] * u[:, 1],
            w[:, 2] * u[:, 0] - w[:, 0] * u[:, 2],
            w[:, 0] * u[:, 1] - w[:, 1] * u[:, 0],
        ),
        axis=1,
    )


def _expm_so3(phi: np.ndarray) -> np.ndarray:
    """exp(hat(phi)) for (B, 3) rotation vectors (Rodrigues), (B, 3, 3)."""
    theta = np.sqrt(np.einsum("bi,bi->b", phi, phi))
    small = theta < 1e-8
    safe = np.where(small, 1.0, theta)
    a = np.where(small, 1.0 - theta**2 / 6.0, np.sin(safe) / safe)
    b = np.where(small, 0.5 - theta**2 / 24.0, (1.0 - np.cos(safe)) / safe**2)
    x, y, z = phi[:, 0], phi[:, 1], phi[:, 2]
    out = np.empty((phi.shape[0], 3, 3))
    xx, yy, zz, xy, xz, yz = x * x, y * y, z * z, x * y, x * z, y * z
    out[:, 0, 0] = 1.0 - b * (yy + zz)
    out[:, 1, 1] = 1.0 - b * (xx + zz)
    out[:, 2, 2] = 1.0 - b * (xx + yy)
    out[:, 0, 1] = -a * z + b * xy
    out[:, 1, 0] = a * z + b * xy
    out[:, 0, 2] = a * y + b * xz
    out[:, 2, 0] = -a * y + b * xz
    out[:, 1, 2] = -a * x + b * yz
    out[:, 2, 1] = a * x + b * yz
    return out


@dataclass
class QuadrotorBatch:
    """State of B quadrotors and their controllers, advanced together.

    Attributes:
        position: (B, 3) m, ENU.
        velocity: (B, 3) m/s.
        rotation: (B, 3, 3) body-to-world rotation matrices.
        omega: (B, 3) body angular velocity, rad/s.
        k_p, k_d: (B, 3) position / velocity gains (per flight, so methods can differ).
        params: vehicle parameters (shared).
        k_r, k_w: attitude gains (shared).
        saturated: (B,) number of steps in which the motors could not give the commanded
            roll/pitch moment or collective thrust.
        allocation: "priority" or "clip" (see :meth:`allocate`).
    """

    position: np.ndarray
    velocity: np.ndarray
    rotation: np.ndarray
    omega: np.ndarray
    k_p: np.ndarray
    k_d: np.ndarray
    params: QuadrotorParams = PAPER_QUADROTOR
    k_r: float = 250.0
    k_w: float = 20.0
    saturated: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    allocation: str = "priority"

    def __post_init__(self) -> None:
        p = self.params
        self._mix = mixer_matrix(p)
        self._unmix = np.linalg.inv(self._mix)
        self._inertia = np.array(p.inertia, dtype=float)
        self._g = p.gravity
        self._tan_tilt = math.tan(p.max_tilt)
        if self.saturated.size != self.position.shape[0]:
            self.saturated = np.zeros(self.position.shape[0], dtype=np.int64)
        self.last_motor_forces = np.zeros((self.position.shape[0], 4))
        if self.allocation not in ("priority", "clip"):
            raise ValueError(f"allocation must be 'priority' or 'clip', got {self.allocation!r}")

    @classmethod
    def at_reference(
        cls,
        position: np.ndarray,
        velocity: np.ndarray,
        acceleration: np.ndarray,
        gains: list[ControllerGains] | ControllerGains,
        params: QuadrotorParams = PAPER_QUADROTOR,
        allocation: str = "priority",
    ) -> QuadrotorBatch:
        """B vehicles on their reference.

        Given position and velocity, the attitude of the thrust that gives ``acceleration``,
        yaw 0, no rotation rate.
        """
        position = np.array(position, dtype=float, ndmin=2)
        count = position.shape[0]
        if isinstance(gains, ControllerGains):
            gains = [gains] * count
        if len(gains) != count:
            raise ValueError(f"{len(gains)} gain sets for {count} vehicles")
        if len({(g.k_r, g.k_w) for g in gains}) != 1:
            raise ValueError("k_r and k_w must be the same for every flight of a batch")
        thrust = np.array(acceleration, dtype=float, ndmin=2) + np.array([0.0, 0.0, params.gravity])
        rotation = _desired_rotation(thrust / np.linalg.norm(thrust, axis=1, keepdims=True))
        return cls(
            position=position.copy(),
            velocity=np.array(velocity, dtype=float, ndmin=2).copy(),
            rotation=rotation,
            omega=np.zeros((count, 3)),
            k_p=np.array([g.k_p for g in gains], dtype=float),
            k_d=np.array([g.k_d for g in gains], dtype=float),
            params=params,
            k_r=gains[0].k_r,
            k_w=gains[0].k_w,
            allocation=allocation,
        )

    @property
    def size(self) -> int:
        """Number of flights B."""
        return int(self.position.shape[0])

    def select(self, keep: np.ndarray) -> None:
        """Keep only the flights ``keep`` (index array or boolean mask), in place."""
        for name in ("position", "velocity", "rotation", "omega", "k_p", "k_d", "saturated",
                     "last_motor_forces"):
            setattr(self, name, getattr(self, name)[keep])

    def control(
        self,
        ref_position: np.ndarray,
        ref_velocity: np.ndarray,
        ref_acceleration: np.ndarray,
        ref_jerk: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Collective thrust (B,) and body moments (B, 3) of the geometric controller."""
        p = self.params
        m, g = p.mass, self._g
        rot = self.rotation
        acc = (
            ref_acceleration
            - self.k_d * (self.velocity - ref_velocity)
            - self.k_p * (self.position - ref_position)
        )
        acc[:, 2] += g
        # tilt limit: keep the horizontal part within tan(60 deg) of the vertical part
        vertical = np.maximum(acc[:, 2], p.thrust_min_factor * g)
        horizontal = np.sqrt(acc[:, 0] ** 2 + acc[:, 1] ** 2)
        scale = np.minimum(1.0, self._tan_tilt * vertical / np.maximum(horizontal, 1e-12))
        acc[:, 0] *= scale
        acc[:, 1] *= scale
        acc[:, 2] = vertical
        norm = np.sqrt(np.einsum("bi,bi->b", acc, acc))
        b3d = acc / norm[:, None]
        # b2_d = b3_d x e1 / |.|, b1_d = b2_d x b3_d (yaw 0)
        b2d = np.stack((np.zeros_like(norm), b3d[:, 2], -b3d[:, 1]), axis=1)
        b2d /= np.sqrt(b3d[:, 2] ** 2 + b3d[:, 1] ** 2)[:, None]
        b1d = _hat_apply(b2d, b3d)
        b3 = rot[:, :, 2]
        thrust = m * np.einsum("bi,bi->b", acc, b3)
        thrust = np.clip(thrust, p.thrust_min_factor * m * g, p.thrust_max_factor * m * g)
        # e_R = vee(R_d^T R - R^T R_d) / 2 with R_d = [b1d b2d b3d]; (R_d^T R)_ij = bid . r_j
        rd_t_r = np.stack((b1d, b2d, b3d), axis=1) @ rot  # (B, 3, 3)
        e_r = 0.5 * np.stack(
            (
                rd_t_r[:, 2, 1] - rd_t_r[:, 1, 2],
                rd_t_r[:, 0, 2] - rd_t_r[:, 2, 0],
                rd_t_r[:, 1, 0] - rd_t_r[:, 0, 1],
            ),
            axis=1,
        )
        e_w = self.omega
        if ref_jerk is not None:
            # w_d (in the desired frame) from the jerk: h = m / f (j - (b3d . j) b3d)
            h = ref_jerk - np.einsum("bi,bi->b", b3d, ref_jerk)[:, None] * b3d
            h *= (1.0 / norm)[:, None]
            w_d = np.stack(
                (-np.einsum("bi,bi->b", h, b2d), np.einsum("bi,bi->b", h, b1d),
                 np.zeros_like(norm)),
                axis=1,
            )
            # R^T R_d w_d = (R_d^T R)^T w_d
            e_w = self.omega - np.einsum("bji,bj->bi", rd_t_r, w_d)
        inertia = self._inertia
        moment = inertia * (-self.k_r * e_r - self.k_w * e_w) + _hat_apply(
            self.omega, inertia * self.omega
        )
        return thrust, moment

    def allocate(self, thrust: np.ndarray, moment: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Motor forces (B, 4) within their limits for a commanded wrench.

        Also returns (B,) booleans: whether the roll/pitch moment or the collective thrust had
        to be cut (a cut of the yaw moment alone is not counted).

        ``allocation="clip"`` clips the mixed forces. ``"priority"`` (default) desaturates like
        common autopilot mixers: roll/pitch moments first (the collective thrust is shifted to
        make room; if even that is not enough, the roll/pitch moment is scaled down to the
        motors' range), then yaw is scaled into what headroom is left. Either way every motor
        stays within [motor_min, motor_max]: the wrench produced is what the motors can give.
        """
        p = self.params
        lo_f, hi_f = p.motor_min, p.motor_max
        if self.allocation == "clip":
            commanded = np.concatenate((thrust[:, None], moment), axis=1) @ self._unmix.T
            forces = np.clip(commanded, lo_f, hi_f)
            return forces, np.any(forces != commanded, axis=1)
        unmix = self._unmix
        roll_pitch = moment[:, :2] @ unmix[:, 1:3].T  # (B, 4) differential part
        low, high = roll_pitch.min(axis=1), roll_pitch.max(axis=1)
        spread = high - low
        scale = np.minimum(1.0, (hi_f - lo_f) / np.maximum(spread, 1e-12))
        collective = np.clip(thrust * unmix[0, 0], lo_f - scale * low, hi_f - scale * high)
        base = collective[:, None] + scale[:, None] * roll_pitch
        yaw = moment[:, 2:3] * unmix[None, :, 3]
        with np.errstate(divide="ignore", invalid="ignore"):
            room = np.where(yaw > 0, (hi_f - base) / yaw, (lo_f - base) / yaw)
        room = np.where(yaw == 0, 1.0, room)
        yaw_scale = np.clip(room.min(axis=1), 0.0, 1.0)
        forces = np.clip(base + yaw_scale[:, None] * yaw, lo_f, hi_f)
        # saturated: roll/pitch or collective thrust cut (a yaw-only cut does not count: yaw is
        # held at 0 and its tiny authority would otherwise dominate the statistic)
        changed = (scale < 1.0) | (np.abs(collective - thrust * unmix[0, 0]) > 1e-9)
        return forces, changed

    def step(
        self,
        dt: float,
        ref_position: np.ndarray,
        ref_velocity: np.ndarray,
        ref_acceleration: np.ndarray,
        ref_jerk: np.ndarray | None = None,
    ) -> None:
        """Advance every flight by ``dt`` seconds towards its reference (all (B, 3) arrays)."""
        thrust, moment = self.control(ref_position, ref_velocity, ref_acceleration, ref_jerk)
        forces, clipped = self.allocate(thrust, moment)
        self.saturated += clipped
        self.last_motor_forces = forces
        actual = forces @ self._mix.T
        f, torque = actual[:, 0], actual[:, 1:]
        inertia = self._inertia
        omega_dot = (torque - _hat_apply(self.omega, inertia * self.omega)) / inertia
        # translational: thrust along the current body z axis
        accel = (f / self.params.mass)[:, None] * self.rotation[:, :, 2]
        accel[:, 2] -= self._g
        self.velocity = self.velocity + dt * accel
        self.position = self.position + dt * self.velocity
        self.omega = self.omega + dt * omega_dot
        self.rotation = self.rotation @ _expm_so3(self.omega * dt)

    def reorthonormalise(self) -> None:
        """Project the rotation matrices back onto SO(3) (round-off over long flights)."""
        u, _, vt = np.linalg.svd(self.rotation)
        self.rotation = u @ vt


def _desired_rotation(b3: np.ndarray) -> np.ndarray:
    """Rotation matrices with third column b3 (B, 3) and yaw 0."""
    b2 = np.stack((np.zeros(b3.shape[0]), b3[:, 2], -b3[:, 1]), axis=1)
    b2 /= np.linalg.norm(b2, axis=1, keepdims=True)
    b1 = _hat_apply(b2, b3)
    return np.stack((b1, b2, b3), axis=2)
