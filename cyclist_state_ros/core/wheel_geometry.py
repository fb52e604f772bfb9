"""Monocular wheel geometry: each wheel ellipse -> the wheel's ground point, with a covariance.

Two independent estimates per wheel, fused in information form:
  (a) ground contact: the ellipse's lowest image point back-projected onto the road (z = 0) with the
      camera height and pitch; noise from the pixel noise (and the mounting pitch's uncertainty)
      propagated through the back-projection's Jacobian;
  (b) apparent size: the wheel seen along the ray through the ellipse centre at the range where a
      wheel of the prior diameter (20-29 inch bicycles: 0.50-0.74 m tyre outer diameter) has the
      measured image size; noise from the diameter prior's spread and the pixel noise.

For (b) and for the heading cue the image ellipse is mapped back, through the projection's local
Jacobian at the wheel centre, onto the plane perpendicular to the line of sight. There the wheel
(a vertical circle of radius r at range D) is an ellipse with semi-axes r / D along the vertical
direction m and r / D * |n . d| across it, n the wheel plane's normal and d the line of sight. So
  D = r / s_major and |n . d| = s_minor / s_major = cos(elevation) |sin(heading - bearing)|,
first-order exact in r / D (verified against CameraModel.project_circle in the tests). The
ellipse is the tyre's outline (CameraModel.project_tyre: a torus of the tread's width), whose
minor axis holds the tread's half image width besides the circle's; mid_plane_axis_ratio takes
that out with a tyre width prior.
The axis ratio leaves heading four-fold ambiguous (bearing +- delta, bearing + pi +- delta); the
rear->front wheel vector and, over time, the direction of motion pick the candidate.
"""
from __future__ import annotations

from dataclasses import dataclass
import math
from typing import NamedTuple

import numpy as np

from cyclist_state_ros.core.camera import CameraModel
from cyclist_state_ros.core.types import Ellipse

INCH = 0.0254


@dataclass(frozen=True)
class WheelGeometryParams:
    """Measurement model of one wheel ellipse. Ranges are what the predictor node accepts."""

    # Tyre outer diameter prior, uniform over [min, max] (m; 20-29 inch rims with tyres). 0.3-1.0.
    wheel_diameter_min: float = 0.50
    wheel_diameter_max: float = 0.74
    # Std of each fitted ellipse parameter (centre, semi-axes), px. 0.1-10.
    ellipse_noise_px: float = 1.0
    # The same for an ellipse inscribed in a detection box (support 0: an edge-on wheel the
    # fitter could not fit; its tilt says nothing of the lean), as a fraction of its semi-major
    # axis (the box's error grows with the wheel). 0.01-1. The shipped detector's thin boxes
    # (w/h < 0.35) on the validation split: bottom edge and half height off by 0.10 and 0.105
    # semi-majors (robust std; 0.36 px for boxes under 25 px tall at 1024 px, 3.2-3.5 px over 60).
    box_ellipse_noise_frac: float = 0.1
    # A fit backed by less of its outline places it less well: the std of its centre and
    # semi-major (the position's cues) is max(ellipse_noise_px, support_noise_px x (1 -
    # support)), px per unit of missing support; its tilt and axis ratio keep ellipse_noise_px.
    # 0-20; 0: every fit ellipse_noise_px. The shipped detector + fitter on the validation
    # and test splits (317 and 348 fits), robust std per parameter: the lowest point's / sqrt 2
    # and the semi-major's 0.15-0.2 px at support 0.94, 0.3-0.9 at 0.7-0.8, 0.9-1.9 at 0.47,
    # 1.6-2.0 at 0.40; the tilt (angle x semi-major) 0.1-0.7 px and the semi-minor 0.3-1.0 px
    # at any.
    # Those errors say about 3.5 under the 1 px floor; 3.5 cost the sample bag's crossing
    # rider its warning (a new track's heading update went wrong on it), 2 was never worse.
    support_noise_px: float = 2.0
    # Std of the camera pitch relative to the road (vehicle pitching, road slope), rad. 0-0.05.
    pitch_sigma: float = 0.001
    # Extra ground-point std for model error (flat road assumption, tangent-point offset), m. 0-1.
    model_sigma: float = 0.05
    # Frames over which the diameter prior's (per-bicycle, constant) error is correlated; its
    # variance is multiplied by this. 1-100.
    size_error_frames: float = 10.0
    # Wheels beyond this horizontal range from the camera are rejected as unusable, m. 5-200.
    max_range: float = 60.0
    # Smallest usable semi-major axis, px. 1-50.
    min_semi_major_px: float = 3.0
    # The tyre's width (tread), mean and std, m. 0-0.15 and 0-0.05. A tyre's outline is a
    # torus's: edge-on a band the tread wide, not a line, so the axis ratio of the ellipse
    # round it overstates |n . d| by up to tyre_width / wheel diameter.
    tyre_width: float = 0.045
    tyre_width_sigma: float = 0.01

    def __post_init__(self) -> None:
        if not 0.1 < self.wheel_diameter_min <= self.wheel_diameter_max:
            raise ValueError('wheel diameter prior must satisfy 0.1 < min <= max, got '
                             f'{self.wheel_diameter_min}..{self.wheel_diameter_max}')
        for name in ('ellipse_noise_px', 'box_ellipse_noise_frac', 'max_range',
                     'min_semi_major_px'):
            if not getattr(self, name) > 0:
                raise ValueError(f'{name} must be positive, got {getattr(self, name)}')
        if self.support_noise_px < 0:
            raise ValueError(f'support_noise_px must be >= 0, got {self.support_noise_px}')
        if self.pitch_sigma < 0 or self.model_sigma < 0:
            raise ValueError('pitch_sigma and model_sigma must be >= 0')
        if self.tyre_width < 0 or self.tyre_width_sigma < 0:
            raise ValueError('tyre_width and tyre_width_sigma must be >= 0, got '
                             f'{self.tyre_width}, {self.tyre_width_sigma}')
        if self.tyre_width >= self.wheel_diameter_min:
            # k = tyre_width / (2 r) must stay below 1 (mid_plane_axis_ratio divides by 1 - k).
            raise ValueError(f'tyre_width {self.tyre_width} must be less than '
                             f'wheel_diameter_min {self.wheel_diameter_min}')

    @property
    def radius_mean(self) -> float:
        return 0.25 * (self.wheel_diameter_min + self.wheel_diameter_max)

    @property
    def radius_sigma(self) -> float:
        # Std of a uniform distribution over the radius interval.
        return 0.5 * (self.wheel_diameter_max - self.wheel_diameter_min) / math.sqrt(12.0)


@dataclass
class WheelsOnGround:
    """Per-wheel estimates for N ellipses (arrays of length N, invalid rows hold NaN).

    xy, cov: fused ground point and its 2x2 covariance (base_link); contact_xy/_cov and size_xy/_cov
    the two estimates before fusion. axis_ratio = |n . d|, bearing = azimuth of the line of sight
    from the camera, cos_elevation of that line, ratio_sigma the ratio's std; delta, delta_sigma:
    |heading - bearing| folded into [0, pi/2] and its std. semi_major_px for size checks in pairing. range_m: horizontal range from
    the camera. reason: why a wheel is invalid ('' when valid).
    """

    valid: np.ndarray
    xy: np.ndarray
    cov: np.ndarray
    contact_xy: np.ndarray
    contact_cov: np.ndarray
    size_xy: np.ndarray
    size_cov: np.ndarray
    axis_ratio: np.ndarray
    bearing: np.ndarray
    cos_elevation: np.ndarray
    ratio_sigma: np.ndarray
    delta: np.ndarray
    delta_sigma: np.ndarray
    semi_major_px: np.ndarray
    range_m: np.ndarray
    tilt: np.ndarray
    tilt_sigma: np.ndarray
    lean_basis: np.ndarray
    reason: list[str]

    def __len__(self) -> int:
        return len(self.valid)

    def heading_candidates(self, i: int) -> np.ndarray:
        """The four headings compatible with wheel i's axis ratio (rad, wrapped to (-pi, pi])."""
        return heading_candidates(self.bearing[i], self.delta[i])


def lean_from_tilt(tilt: np.ndarray, tilt_sigma: np.ndarray, lean_basis: np.ndarray,
                   heading: float, max_lean: float = 0.6) -> tuple[np.ndarray, np.ndarray]:
    """Bicycle lean (rad, + to its left) of wheels whose major axes tilt by `tilt`
    (wheels_on_ground's tilt, tilt_sigma, lean_basis rows), for a frame heading `heading` (the
    direction of motion: the lean's sign flips with it); and its std (large where
    the tilt says little of the lean: a wheel seen from the side, where leaning only shortens it;
    NaN and inf where no lean within max_lean fits the tilt)."""
    tilt, tilt_sigma = np.asarray(tilt, float), np.asarray(tilt_sigma, float)
    k = np.asarray(lean_basis, float).reshape(-1, 3, 2)
    a = -math.sin(heading) * k[:, 0] + math.cos(heading) * k[:, 1]  # n x d at zero lean
    b = k[:, 2]
    # The major axis, cos(phi) a + sin(phi) b, is parallel to (cos tilt, sin tilt): solve tan(phi).
    ct, st = np.cos(tilt), np.sin(tilt)
    num = st * a[:, 0] - ct * a[:, 1]
    den = ct * b[:, 1] - st * b[:, 0]
    lean = np.arctan(num / np.where(np.abs(den) < 1e-12, 1e-12, den))
    c, s = np.cos(lean), np.sin(lean)
    u = c[:, None] * a + s[:, None] * b
    du = -s[:, None] * a + c[:, None] * b
    # d(tilt)/d(lean) of the predicted axis direction u(lean).
    slope = (u[:, 0] * du[:, 1] - u[:, 1] * du[:, 0]) / np.maximum(np.sum(u * u, 1), 1e-12)
    sigma = tilt_sigma / np.maximum(np.abs(slope), 1e-9)
    bad = ~np.isfinite(lean) | (np.abs(lean) > max_lean)
    return np.where(bad, np.nan, lean), np.where(bad, np.inf, sigma)


def mid_plane_axis_ratio(outline_ratio: float, outline_sigma: float,
                         params: WheelGeometryParams) -> tuple[float, float]:
    """|n . d| of the tyre's circle (and its std) from the axis ratio q of the ellipse round
    its outline. A tyre of round cross-section (tube radius w / 2) is its tube's centre circle
    (radius r - w / 2) grown by w / 2 all round: across the line of sight both semi-axes gain
    w / 2, the major stays r, so q = rho (1 - k) + k with k = tyre_width / (2 r), i.e.
    rho = (q - k) / (1 - k); the std adds the tread and wheel size priors' spread through k."""
    k = params.tyre_width / (2.0 * params.radius_mean)
    if k <= 0.0:
        return outline_ratio, outline_sigma
    rho = min(max((outline_ratio - k) / (1.0 - k), 0.0), 1.0)
    k_sigma = k * math.hypot(params.tyre_width_sigma / params.tyre_width,
                             params.radius_sigma / params.radius_mean)
    return rho, math.hypot(outline_sigma, (1.0 - rho) * k_sigma) / (1.0 - k)


def heading_candidates(bearing: float, delta: float) -> np.ndarray:
    """The four headings at |heading - bearing| = delta modulo pi (rad, wrapped to (-pi, pi])."""
    bearing, delta = float(bearing), float(delta)
    return np.array([wrap_angle(h) for h in (bearing + delta, bearing - delta,
                                             bearing + math.pi + delta, bearing + math.pi - delta)])


def wrap_angle(a: np.ndarray | float) -> np.ndarray | float:
    """Angles to (-pi, pi]."""
    # Whole turns off, not arctan2(sin, cos). Long arrays (particles) count the turns with
    # ceil, which is vectorised where np.mod calls fmod per element (a quarter of the time at
    # 2,000); short ones take np.mod, one numpy call fewer.
    if isinstance(a, (float, int)):
        return math.pi - (math.pi - a) % (2.0 * math.pi)
    a = np.asarray(a, dtype=float)
    if a.size < 128:
        return np.pi - np.mod(np.pi - a, 2.0 * np.pi)
    return a - 2.0 * np.pi * np.ceil((a - np.pi) / (2.0 * np.pi))


def _inv2(a: float, b: float, d: float) -> tuple[float, float, float]:
    """Inverse of the symmetric 2x2 [[a, b], [b, d]] as (a', b', d'); NaN when singular."""
    det = a * d - b * b
    if det == 0.0:
        return math.nan, math.nan, math.nan
    return d / det, -b / det, a / det


class _CameraTerms:
    """A camera's mounting as plain floats, for the per-wheel scalar loop."""

    def __init__(self, camera: CameraModel) -> None:
        self.r = camera.rotation_base_from_optical.tolist()  # rows of base_from_optical
        self.px, self.py, self.pz = camera.position.tolist()
        self.fx, self.fy, self.cx, self.cy = camera.fx, camera.fy, camera.cx, camera.cy
        self.forward = (math.cos(camera.yaw), math.sin(camera.yaw))

    def ray(self, u: float, v: float) -> tuple[float, float, float]:
        """Pixel -> ray direction in base_link (not normalised)."""
        xo, yo = (u - self.cx) / self.fx, (v - self.cy) / self.fy
        r = self.r
        return (r[0][0] * xo + r[0][1] * yo + r[0][2], r[1][0] * xo + r[1][1] * yo + r[1][2],
                r[2][0] * xo + r[2][1] * yo + r[2][2])

    def ground(self, u: float, v: float) -> tuple[float, float]:
        """Pixel -> its ray's point on the road (z = 0); NaN where the ray misses it."""
        dx, dy, dz = self.ray(u, v)
        norm = math.sqrt(dx * dx + dy * dy + dz * dz)
        if not dz / norm < -1e-9:  # CameraModel.pixel_to_plane's test
            return math.nan, math.nan
        s = -self.pz / dz
        return self.px + s * dx, self.py + s * dy


# WheelsOnGround's per-wheel cues, in the order _one_wheel gives them.
_CUE_FIELDS = ('axis_ratio', 'ratio_sigma', 'bearing', 'cos_elevation', 'delta', 'delta_sigma',
               'range_m', 'tilt', 'tilt_sigma')
_RANGE_CUE = _CUE_FIELDS.index('range_m')


class _WheelRow(NamedTuple):
    """One wheel's estimates in plain floats."""

    hit: bool        # the lowest point's ray (and its finite-difference probes) meets the road
    ahead: bool      # the contact point is in front of the camera
    # The fused, contact and size estimates, each x, y, var x, cov xy, var y.
    position: tuple[float, ...]
    cues: tuple[float, ...]  # _CUE_FIELDS
    lean_basis: list[tuple[float, float]]  # 3 x 2


def _one_wheel(cx: float, cy: float, a: float, b: float, angle: float, boxed: bool,
               backed: float, cam: _CameraTerms, params: WheelGeometryParams) -> _WheelRow:
    """One ellipse's estimates (see wheels_on_ground), in plain floats: for the handful of
    wheels of a frame, numpy's per-call overhead is most of the time of a vectorised version."""
    sigma_px = (max(params.box_ellipse_noise_frac * a, params.ellipse_noise_px) if boxed
                else params.ellipse_noise_px)
    # A box's inscribed ellipse is never trusted more than a fit. place_px: the std of the
    # centre and semi-major, which a fit backed by less of its outline gets less right.
    missing = min(max(1.0 - (0.0 if math.isnan(backed) else backed), 0.0), 1.0)  # NaN: none
    place_px = sigma_px if boxed else max(sigma_px, params.support_noise_px * missing)
    ca, sa = math.cos(angle), math.sin(angle)

    # (a) ground contact of the ellipse's lowest image point (y(t) = cy + a s cos t + b c sin t
    # is largest at t = atan2(b c, a s)); its Jacobian by finite differences.
    t = math.atan2(b * ca, a * sa)
    lu = cx + a * ca * math.cos(t) - b * sa * math.sin(t)
    lv = cy + math.hypot(a * sa, b * ca)
    step = 0.5
    g0x, g0y = cam.ground(lu, lv)
    gux, guy = cam.ground(lu + step, lv)
    gvx, gvy = cam.ground(lu, lv + step)
    hit = not (math.isnan(g0x) or math.isnan(gux) or math.isnan(gvx))
    j00, j10 = (gux - g0x) / step, (guy - g0y) / step  # d ground / d u
    j01, j11 = (gvx - g0x) / step, (gvy - g0y) / step  # d ground / d v
    # Lowest point = centre + half height: both noisy; pitch shifts v by fy * pitch error.
    du = 2.0 * place_px ** 2
    dv = du + (cam.fy * params.pitch_sigma) ** 2
    model_var = params.model_sigma ** 2
    c00 = j00 * j00 * du + j01 * j01 * dv + model_var
    c01 = j00 * j10 * du + j01 * j11 * dv
    c11 = j10 * j10 * du + j11 * j11 * dv + model_var

    # (b) apparent size: pull the image ellipse back onto the plane perpendicular to the ray.
    d0, d1 = (cx - cam.cx) / cam.fx, (cy - cam.cy) / cam.fy
    norm = math.sqrt(d0 * d0 + d1 * d1 + 1.0)
    d0, d1, d2 = d0 / norm, d1 / norm, 1.0 / norm
    r = cam.r
    up0, up1, up2 = r[2][0], r[2][1], r[2][2]  # base_link's z in the optical frame
    dot = d0 * up0 + d1 * up1 + d2 * up2
    m0, m1, m2 = up0 - dot * d0, up1 - dot * d1, up2 - dot * d2
    norm = math.sqrt(m0 * m0 + m1 * m1 + m2 * m2)
    m0, m1, m2 = m0 / norm, m1 / norm, m2 / norm
    n0, n1, n2 = d1 * m2 - d2 * m1, d2 * m0 - d0 * m2, d0 * m1 - d1 * m0  # d x m
    # Pinhole Jacobian at unit range along the ray, du = fx / Z (dX - X/Z dZ), applied to the
    # plane's axes m and n: rows pixel u, v; columns m, n.
    xn, yn = d0 / d2, d1 / d2
    ku, kv = cam.fx / d2, cam.fy / d2
    a00, a01 = ku * (m0 - xn * m2), ku * (n0 - xn * n2)
    a10, a11 = kv * (m1 - yn * m2), kv * (n1 - yn * n2)
    ia, ib = 1.0 / (a * a), 1.0 / (b * b)  # the image ellipse's quadratic form R diag R^T
    q00 = ca * ca * ia + sa * sa * ib
    q11 = sa * sa * ia + ca * ca * ib
    q01 = ca * sa * (ia - ib)
    # On the plane: J^T Q J.
    t00, t01 = q00 * a00 + q01 * a10, q00 * a01 + q01 * a11
    t10, t11 = q01 * a00 + q11 * a10, q01 * a01 + q11 * a11
    p00 = a00 * t00 + a10 * t10
    p01 = a00 * t01 + a10 * t11
    p11 = a01 * t01 + a11 * t11
    # Its eigenvalues: the larger by the stable root, the smaller (the major axis') from the
    # determinant, which keeps its precision for thin ellipses.
    half_tr, half_diff = 0.5 * (p00 + p11), 0.5 * (p00 - p11)
    lam1 = max(half_tr + math.hypot(half_diff, p01), 1e-300)
    lam0 = max((p00 * p11 - p01 * p01) / lam1, 1e-300)
    # The major axis' direction: the eigenvector of lam0, from the better-conditioned row.
    if abs(p00 - lam0) >= abs(p11 - lam0):
        e0, e1 = -p01, p00 - lam0
        if e0 == 0.0 and e1 == 0.0:
            e0, e1 = 1.0, 0.0
    else:
        e0, e1 = p11 - lam0, -p01
        if e0 == 0.0 and e1 == 0.0:
            e0, e1 = 0.0, 1.0
    s_major = 1.0 / math.sqrt(lam0)
    outline_ratio = math.sqrt(lam0 / lam1)
    outline_sigma = sigma_px / a * math.sqrt(1.0 + outline_ratio ** 2)
    ratio, ratio_sigma = mid_plane_axis_ratio(outline_ratio, outline_sigma, params)

    dist = params.radius_mean / s_major
    b0 = r[0][0] * d0 + r[0][1] * d1 + r[0][2] * d2  # the ray in base_link
    b1 = r[1][0] * d0 + r[1][1] * d1 + r[1][2] * d2
    sx, sy = cam.px + dist * b0, cam.py + dist * b1
    horiz = math.hypot(b0, b1)
    bx, by = b0 / max(horiz, 1e-12), b1 / max(horiz, 1e-12)
    # Range error: diameter prior spread and the semi-major's pixel noise; across: centre noise.
    # The diameter prior's error is the same in every frame of one bicycle: inflate it so a
    # filter averaging frames does not treat it as independent noise.
    rel_sigma = math.hypot(params.radius_sigma / params.radius_mean
                           * math.sqrt(params.size_error_frames), place_px / a)
    along_var = (dist * horiz * rel_sigma) ** 2
    across_var = (dist * place_px / cam.fx) ** 2
    s00 = along_var * bx * bx + across_var * by * by + model_var
    s01 = (along_var - across_var) * bx * by
    s11 = along_var * by * by + across_var * bx * bx + model_var

    # Information-form fusion of the two.
    i00, i01, i11 = _inv2(c00, c01, c11)
    k00, k01, k11 = _inv2(s00, s01, s11)
    f00, f01, f11 = _inv2(i00 + k00, i01 + k01, i11 + k11)
    hx = i00 * g0x + i01 * g0y + k00 * sx + k01 * sy
    hy = i01 * g0x + i11 * g0y + k01 * sx + k11 * sy
    x, y = f00 * hx + f01 * hy, f01 * hx + f11 * hy
    range_m = math.hypot(x - cam.px, y - cam.py)
    ahead = (g0x - cam.px) * cam.forward[0] + (g0y - cam.py) * cam.forward[1] > 0.0

    # Heading cue: |n . d| = cos(elev) |sin(heading - bearing)| (the tread's share taken out).
    # arcsin is flat near 90 deg and the ratio is capped at cos(elev), so a linearised std (and
    # the point estimate) would be biased there: use the interval that ratio +- 1 std maps to.
    ce = max(horiz, 1e-9)
    delta_lo = math.asin(min(max((ratio - ratio_sigma) / ce, 0.0), 1.0))
    delta_hi = math.asin(min(max((ratio + ratio_sigma) / ce, 0.0), 1.0))
    bearing = math.atan2(y - cam.py, x - cam.px)
    # Lean cue: the major axis' tilt from the vertical m toward n (folded into (-pi/2, pi/2]).
    # An ellipse's orientation is known to about sigma / (a - b) (sigma / a when thin, as the
    # evaluation's noise model): nothing for a near-circle; a box's inscribed ellipse is upright
    # whatever the lean.
    tilt = math.atan(e1 / (1e-12 if abs(e0) < 1e-12 else e0))
    tilt_sigma = math.nan if boxed else min(sigma_px / max(a - b, 1e-6), math.pi)
    # A circle of normal n seen along d keeps its full-length diameter along n x d. With heading
    # psi and lean phi (+ left), n = cos(phi) (-sin psi, cos psi, 0) - sin(phi) z: the crosses of
    # x, y and -z with d, in the (m, n) plane, give the tilt of any heading and lean. For an
    # axis e, (e x d) . m = e . (d x m) = e . n and (e x d) . n = e . (d x n) = -e . m.
    lean_basis = []
    for row, sign in zip(r, (1.0, 1.0, -1.0)):
        lean_basis.append(((row[0] * n0 + row[1] * n1 + row[2] * n2) * sign,
                           -(row[0] * m0 + row[1] * m1 + row[2] * m2) * sign))
    return _WheelRow(hit, ahead,
                     (x, y, f00, f01, f11, g0x, g0y, c00, c01, c11, sx, sy, s00, s01, s11),
                     (ratio, ratio_sigma, bearing, horiz, 0.5 * (delta_lo + delta_hi),
                      max(0.5 * (delta_hi - delta_lo), 1e-3), range_m, tilt, tilt_sigma),
                     lean_basis)


def wheels_on_ground(ellipses: list[Ellipse], camera: CameraModel,
                     params: WheelGeometryParams = WheelGeometryParams(),
                     from_box: np.ndarray | None = None,
                     support: np.ndarray | None = None) -> WheelsOnGround:
    """Ground points, covariances and heading cues of the wheels behind the ellipses.

    from_box: (N,) bool, True where the ellipse is a detection box's inscribed one (pixel noise
    box_ellipse_noise_frac of its semi-major, no lean cue). support: (N,) the fitter's support
    of each ellipse (pixel noise grows as it falls, support_noise_px); None: exact outlines
    with ellipse_noise_px of noise (ground truth)."""
    n = len(ellipses)
    boxed = ([False] * n if from_box is None
             else np.asarray(from_box, dtype=bool).reshape(-1).tolist())
    if len(boxed) != n:
        raise ValueError(f'from_box has {len(boxed)} entries for {n} ellipses')
    backed = ([1.0] * n if support is None
              else np.asarray(support, dtype=float).reshape(-1).tolist())
    if len(backed) != n:
        raise ValueError(f'support has {len(backed)} entries for {n} ellipses')
    cam = _CameraTerms(camera)
    reason, valid, positions, cues, semi_major, lean_basis = [], [], [], [], [], []
    for e, box, sup in zip(ellipses, boxed, backed):
        shape = (e.center_x, e.center_y, e.semi_major, e.semi_minor, e.angle)
        why = ''
        if not all(map(math.isfinite, shape)):
            why, shape = 'non-finite ellipse parameter', (1.0, 1.0, 10.0, 10.0, 0.0)
        elif e.semi_minor <= 0.0 or e.semi_major < params.min_semi_major_px:
            why = (f'degenerate ellipse (semi-axes {e.semi_major:.2f}, {e.semi_minor:.2f} px; '
                   f'need minor > 0 and major >= {params.min_semi_major_px} px)')
            shape = shape[:2] + (10.0, 10.0) + shape[4:]
        row = _one_wheel(*shape, box, sup, cam, params)
        range_m = row.cues[_RANGE_CUE]
        if why:
            pass
        elif not row.hit:
            why = 'lowest point at or above the horizon: no ground intersection'
        elif range_m > params.max_range:
            why = f'wheel at {range_m:.1f} m, beyond max_range {params.max_range} m'
        elif not row.ahead:  # the size estimate sits behind the camera only for nonsense ellipses
            why = 'ground point behind the camera'
        reason.append(why)
        valid.append(not why)
        # An unusable wheel has no ground point: its position estimates go (the cues stay).
        positions.append((math.nan,) * len(row.position) if why else row.position)
        cues.append(row.cues)
        semi_major.append(shape[2])
        lean_basis.append(row.lean_basis)
    pos = np.array(positions, dtype=float).reshape(-1, 3, 5)  # fused, contact, size

    def covariances(k: int) -> np.ndarray:
        return pos[:, k, [2, 3, 3, 4]].reshape(-1, 2, 2)
    cue = dict(zip(_CUE_FIELDS, np.array(cues, dtype=float).reshape(-1, len(_CUE_FIELDS)).T))
    return WheelsOnGround(valid=np.array(valid, dtype=bool), xy=pos[:, 0, :2],
                          cov=covariances(0), contact_xy=pos[:, 1, :2],
                          contact_cov=covariances(1), size_xy=pos[:, 2, :2],
                          size_cov=covariances(2),
                          semi_major_px=np.array(semi_major, dtype=float),
                          lean_basis=np.array(lean_basis, dtype=float).reshape(-1, 3, 2),
                          reason=reason, **cue)
