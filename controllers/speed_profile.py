"""A path's speed profile (article §11.1): the limits that shape it, the envelopes it is built from, and
the speed a tracker is commanded along it, with the limits of the truck as loaded (tip-over, forward
tip, steer-wheel grip, the join).

SpeedProfile is the profile's half of controllers/path.py's Path, which holds the samples (s, curvature,
direction, the direction segments) this arithmetic reads. A C port of the profile follows this module.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import NamedTuple, Sequence

import numpy as np

from forklift_cosim.plant import linearise
from forklift_cosim.plant.params import ParameterError, PlantParams

from .tracker_settings import check_finite, setting


@dataclass(frozen=True)
class SpeedProfileSettings:
    """Limits that shape a path's speed profile, and its sample spacing. SI units.

    The curvature limit is v <= sqrt(a_lat/|kappa|), a_lat the smaller of lateral_accel_max and
    the tip-over limit of the truck as loaded (tip_lateral_accel: payload and fork height, the
    tilted tipping axis, braking at decel_max in the curve), which Path.update_load applies online.
    """

    cruise_speed: float = setting(1.5, "m/s", "speed profile: forward cruise speed", min=0.0)
    reverse_speed: float = setting(0.8, "m/s", "speed profile: reverse speed", min=0.0)
    lateral_accel_max: float = setting(0.8, "m/s2", "speed profile: lateral acceleration limit", min=0.0)
    accel_max: float = setting(0.5, "m/s2", "speed profile: acceleration limit", min=0.0,
                               fmu_name="profile_accel_max")
    decel_max: float = setting(0.6, "m/s2", "speed profile: braking limit (with accel_max, the longitudinal "
                               "margin of the tip-over limit)", min=0.0, fmu_name="profile_decel_max")
    approach_speed: float = setting(0.3, "m/s", "speed profile: final approach speed", min=0.0)
    approach_distance: float = setting(1.5, "m", "speed profile: length of the final approach", min=0.0)
    tip_safety: float = setting(0.7, "1", "speed profile: fraction of the tip-over speed allowed", min=0.0,
                                max=1.0)
    sample_spacing: float = setting(0.03, "m", "speed profile: arc length between path samples", min=0.005,
                                    max=0.2)

    def validate(self) -> None:
        check_finite(self, (f.name for f in fields(self)), positive=True)
        if self.tip_safety > 1.0:
            raise ParameterError("tip_safety", self.tip_safety, "(0, 1]")
        slowest = min(self.cruise_speed, self.reverse_speed)
        if self.approach_speed > slowest:
            raise ParameterError("approach_speed", self.approach_speed,
                                 f"<= cruise_speed and reverse_speed ({slowest:g} m/s)")
        if not 0.005 <= self.sample_spacing <= 0.2:
            raise ParameterError("sample_spacing", self.sample_spacing, "[0.005, 0.2] m")


def tip_lateral_accel(plant: PlantParams, payload_mass: float, fork_height: float, longitudinal_accel: float,
                      safety: float) -> float:
    """Lateral acceleration [m/s^2] the speed profile allows against tipping: safety^2 times the plant's
    own limit (plant.linearise.tip_lateral_accel: the tilted axis of the stability triangle, payload and
    fork height), with longitudinal_accel [m/s^2] of inertial load towards the steer wheel as the margin
    (accelerating forwards, or braking in reverse, narrows the triangle under the CoG). A speed safety
    factor s on v = sqrt(a_y R) is s^2 on a_y. 0 when that acceleration alone would tip the truck."""
    limit = linearise.tip_lateral_accel(plant, payload_mass, fork_height, accel=longitudinal_accel)
    return safety**2 * max(limit, 0.0)


class Segment(NamedTuple):
    """One direction segment of a path's samples: uniform arc-length spacing, one direction of travel."""

    first: int  # first sample index
    last: int  # last sample index (inclusive)
    s_first: float
    spacing: float
    direction: int


class SpeedProfile:
    """The speed profile of a Path (the base it inherits): signed speed per sample, rebuilt when the
    truck's load changes (update_load), and the speed commands read from it. Attributes it sets:
    speed, lateral_accel_limit, braking_limit, tip_lateral_limit, sway_yaw_accel, authority_yaw_accel.
    It reads the Path's settings, s, curvature, direction, length and direction segments."""

    settings: SpeedProfileSettings
    s: np.ndarray
    curvature: np.ndarray
    direction: np.ndarray
    length: float
    _segments: Sequence[Segment]

    def _init_profile(self) -> None:
        self.braking_limit = math.inf  # m/s^2, the forward tip's (update_load)
        self.tip_lateral_limit = math.inf  # m/s^2, the tip-over part of lateral_accel_limit (update_load)
        self.sway_yaw_accel = self.authority_yaw_accel = math.inf  # rad/s^2, join_speed's (update_load)
        self.yaw_accel_limit = math.inf  # rad/s^2, into a bend (update_load)
        self._set_lateral_accel(self.settings.lateral_accel_max)

    # Hysteresis of update_load: a tighter limit is applied once it is 0.2 % tighter (well inside
    # tip_safety), a looser one once 2 % looser, so raising the forks does not rebuild every step.
    TIGHTER, LOOSER = 0.002, 0.02

    def _set_lateral_accel(self, lateral_accel: float) -> None:
        self.lateral_accel_limit = float(lateral_accel)
        accel, brake = self._speed_envelopes()
        self.speed = self.direction * np.minimum(accel, brake)
        self.speed.flags.writeable = False
        self._accel, self._brake = accel.tolist(), brake.tolist()

    def update_load(self, plant: PlantParams, payload_mass: float, fork_height: float) -> bool:
        """Apply the tip-over limit of the truck as loaded now (tip_lateral_accel) to the profile.

        The profile's lateral-acceleration limit becomes min(lateral_accel_max, tip limit) at this
        payload [kg] and fork height [m]; True when the profile changed (with hysteresis). The one
        limit PathLQR, PathMPPI and PathPID share. The braking limit (braking_limit) likewise becomes
        tip_safety^2 times the deceleration that tips the truck forward (linearise.tip_braking_decel)."""
        st = self.settings
        # The worst longitudinal case in a curve: the larger of the profile's accel and brake limits.
        margin = max(st.accel_max, st.decel_max)
        self.tip_lateral_limit = tip_lateral_accel(plant, payload_mass, fork_height, margin, st.tip_safety)
        limit = min(st.lateral_accel_max, self.tip_lateral_limit)
        # Forward tip about the front axle: braking forward (accelerating in reverse) at most tip_safety^2
        # of the deceleration that tips the loaded truck (issue 25: 1500 kg at 2.5 m tips at 0.85 m/s^2).
        braking = st.tip_safety**2 * linearise.tip_braking_decel(plant, payload_mass, fork_height)
        # Yaw authority: the steer wheel's grip, with the load that braking in the curve moves off it
        # (1500 kg at 2.5 m braking at 0.6 m/s^2 leaves it 0.94 of its 3.2 kN), the same safety fraction.
        grip = linearise.steer_grip_lateral_accel(plant, payload_mass, fork_height, -min(st.decel_max, braking))
        limit = min(limit, st.tip_safety**2 * grip)
        limit = max(limit, 1e-3)  # a truck that would tip braking straight ahead still creeps on straights
        entry = self._join_limits(plant, payload_mass, fork_height, -min(st.decel_max, braking))
        if (self._unchanged(self.lateral_accel_limit, limit) and self._unchanged(self.braking_limit, braking)
                and self._unchanged(self.yaw_accel_limit, entry)):
            return False
        self.braking_limit = braking
        self.yaw_accel_limit = entry
        self._set_lateral_accel(limit)
        return True

    def steer_bound(self, v: float, wheelbase: float) -> float:
        """|delta| [rad] at which a turn at speed v [m/s] reaches the tip-over limit of the truck as loaded,
        v^2 tan|delta| / L = tip_lateral_limit (the bound PathMPC's plan keeps, soft): a truck joining its
        path from far off turns in no harder than its load allows (issue 25: LTR 1.0 from 1 m off at 30 deg)."""
        return math.atan(self.tip_lateral_limit * wheelbase / max(v * v, 1e-9))

    def _join_limits(self, plant: PlantParams, payload_mass: float, fork_height: float, braking: float) -> float:
        """The two limits of a joining truck's speed (join_speed), from the truck as loaded; returns the yaw
        acceleration [rad/s^2] the profile allows into a bend (yaw_accel_limit), braking [m/s^2, < 0] there:
        - the tail's sway: the CoG sits cg_x behind the front axle, so a yaw acceleration r' swings it
          sideways at cg_x |r'|, at most tip_lateral_limit (§10: the tail moves first);
        - yaw authority: about the front axle (its stiff, heavily loaded tyres hold it) the steer tyre
          alone accelerates the yaw, F_r L = I_A r' with I_A = I_z + m cg_x^2, and it grips at most
          mu N_r. Near the path (delta ~ 0) the steer swinging at its slew asks r' = v delta' / L, so
          v <= tip_safety mu N_r L^2 / (I_A delta'); force is linear in v there, so tip_safety is the
          fraction of that speed, as of the tip-over speed. At rated load with the forks at 2.5 m the
          steer wheel carries 9 % of the weight against the load's yaw inertia: 0.35 m/s at 3 rad/s
          (empty: 1.8, above the sway's 0.97). Measured (the envelope's 1 m, 30 deg start, loaded forks
          high): joining at 1.5 m/s the steer tyre ran at 95-100 % of its grip, the truck overshot the
          path by 12 cm and hunted with the tyre saturated; the linear design model knows no grip.
        Into a bend the profile asks r' = v^2 dkappa/ds, so there the force grows with v^2 and the yaw
        authority counts at tip_safety^2, with the steer-wheel load the profile's braking leaves."""
        st = self.settings
        cg_x = plant.cg_x(payload_mass)
        self.sway_yaw_accel = self.tip_lateral_limit / cg_x if cg_x > 0.0 else math.inf  # rad/s^2
        inertia = plant.yaw_inertia(payload_mass) + plant.mass_total(payload_mass) * cg_x**2
        grip = plant.friction_coefficient * plant.wheelbase / inertia  # rad/s^2 per N on the steer wheel
        self.authority_yaw_accel = st.tip_safety * grip * plant.axle_loads(payload_mass, fork_height)[1]
        braked = plant.axle_loads(payload_mass, fork_height, braking)[1]
        # floored as the lateral limit is: 0 would give 0/0 on a straight
        return max(min(self.sway_yaw_accel, st.tip_safety**2 * grip * braked), 1e-3)

    def join_speed(self, steer: float, wheelbase: float, steer_rate: float) -> float:
        """Speed [m/s] of a truck joining its path from far off, the steer swinging at steer_rate [rad/s] from
        steer [rad], a rear-steer truck's yaw accelerating at r' = v sec^2(delta) delta' / L (_join_limits):
        no faster than the sway of its tail at the tip-over limit allows (measured: the empty truck unwinding
        its steer at the axis' 3 rad/s at 1.07 m/s, a 1 m, 30 deg join, swung its CoG at 2.9 m/s^2, LTR 1.0),
        nor than its steer tyre's grip gives the yaw authority for near the path."""
        sway = self.sway_yaw_accel * wheelbase * math.cos(steer) ** 2 / steer_rate
        return min(sway, self.authority_yaw_accel * wheelbase / steer_rate)

    def join_speed_command(self, speed_ref: float, v: float, steer: float, wheelbase: float,
                           steer_rate: float) -> float:
        """speed_ref [m/s] capped at join_speed, but no lower than the measured |v| less what the profile's
        braking limit takes off in JOIN_BRAKING_TIME: the cap is approached braking at about that limit, not by
        a step the speed loop would brake hard to follow (c10: a step from 0.96 to 0.54 m/s tipped a raised
        load forward, LTR 1.02)."""
        braking = min(self.settings.decel_max, self.braking_limit)
        floor = max(abs(v) - braking * self.JOIN_BRAKING_TIME, 0.0)
        cap = max(self.join_speed(steer, wheelbase, steer_rate), floor)
        return math.copysign(min(abs(speed_ref), cap), speed_ref)

    # s: the speed error the default speed PI (kp 600 A/(m/s), 12 N/A) turns into about the braking limit
    # on the loaded truck: 0.5 s x 0.4 m/s^2 x 600 A/(m/s) x 12 N/A / 3.8 t = 0.38 m/s^2.
    JOIN_BRAKING_TIME = 0.5

    def _unchanged(self, current: float, limit: float) -> bool:
        """Within the hysteresis band of current (TIGHTER, LOOSER)."""
        return current * (1.0 - self.TIGHTER) <= limit <= current * (1.0 + self.LOOSER)

    def _speed_envelopes(self) -> tuple[np.ndarray, np.ndarray]:
        """Unsigned speed envelopes: (accelerating from each segment's start, braking to each segment's end).

        The profile is their minimum. The tracker looks ahead on the first and not on the second,
        so a truck at rest gets a non-zero reference yet still stops at the end, not short of it.
        """
        st = self.settings
        kappa = np.abs(self.curvature)
        with np.errstate(divide="ignore"):
            radius = 1.0 / kappa
        cap = np.sqrt(self.lateral_accel_limit * radius)
        # Into and out of a bend the yaw accelerates at v^2 dkappa/ds: at most yaw_accel_limit (_join_limits;
        # issue 25, c10: 1500 kg entering the 2.5 m aisle turn's 1 m clothoid at 2.2 m/s saturated the steer
        # tyre, and the truck spun off the path).
        for seg in self._segments:
            part = slice(seg.first, seg.last + 1)
            if seg.last > seg.first:
                with np.errstate(divide="ignore"):
                    entry = np.sqrt(self.yaw_accel_limit / np.abs(np.gradient(self.curvature[part], seg.spacing)))
                cap[part] = np.minimum(cap[part], entry)
        cap = np.minimum(cap, np.where(self.direction > 0, st.cruise_speed, st.reverse_speed))
        cap = np.where(self.s >= self.length - st.approach_distance, np.minimum(cap, st.approach_speed), cap)
        accel = cap.copy()
        brake = cap.copy()
        for seg in self._segments:
            # the forward tip bounds braking forwards and speeding up in reverse (the load ahead)
            forward = seg.direction > 0
            accel_max = st.accel_max if forward else min(st.accel_max, self.braking_limit)
            decel_max = min(st.decel_max, self.braking_limit) if forward else st.decel_max
            accel[seg.first] = 0.0
            for i in range(seg.first + 1, seg.last + 1):
                accel[i] = min(cap[i], math.sqrt(accel[i - 1] ** 2 + 2.0 * accel_max * seg.spacing))
            brake[seg.last] = 0.0
            for i in range(seg.last - 1, seg.first - 1, -1):
                brake[i] = min(cap[i], math.sqrt(brake[i + 1] ** 2 + 2.0 * decel_max * seg.spacing))
        return accel, brake

    # --- the commands ---------------------------------------------------------------------------------------
    def reference_speed(self, s: float, segment: int, lookahead: float) -> float:
        """Signed speed command [m/s] at arc length s [m]: the acceleration envelope `lookahead` [m]
        ahead (within the segment) and the braking envelope at s, so it starts from rest and stops on the end.
        The envelope ahead counts only where it is higher than here: where the profile's cap drops (the
        final approach, a bend) the braking envelope brings the speed down, and the look ahead would
        step the command down by the difference (issue 25: 0.6 to 0.3 m/s at once 1.8 m before the
        end, a braking step that tipped a raised load forward, LTR 1.25)."""
        seg = self._segments[segment]
        i, w = self._locate(seg, s + lookahead)
        accel = self._lerp(self._accel, i, w)
        i, w = self._locate(seg, s)
        accel = max(accel, self._lerp(self._accel, i, w))
        return seg.direction * min(accel, self._lerp(self._brake, i, w))

    def _locate(self, seg: Segment, s: float) -> tuple[int, float]:
        """Sample index a and weight w of arc length s within a segment (clamped), uniform spacing."""
        u = (s - seg.s_first) / seg.spacing
        if u <= 0.0:
            return seg.first, 0.0
        a = seg.first + int(u)
        if a >= seg.last:
            return seg.last - 1, 1.0
        return a, u - (a - seg.first)

    @staticmethod
    def _lerp(values: list, a: int, w: float) -> float:
        return values[a] + w * (values[a + 1] - values[a])
