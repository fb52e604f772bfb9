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


def mid_plane_axis_ratio(outline_ratio: np.ndarray, outline_sigma: np.ndarray,
                         params: WheelGeometryParams) -> tuple[np.ndarray, np.ndarray]:
    """|n . d| of the tyre's circle (and its std) from the axis ratio q of the ellipse round
    its outline. A tyre of round cross-section (tube radius w / 2) is its tube's centre circle
    (radius r - w / 2) grown by w / 2 all round: across the line of sight both semi-axes gain
    w / 2, the major stays r, so q = rho (1 - k) + k with k = tyre_width / (2 r), i.e.
    rho = (q - k) / (1 - k); the std adds the tread and wheel size priors' spread through k."""
    q = np.asarray(outline_ratio, dtype=float)
    k = params.tyre_width / (2.0 * params.radius_mean)
    if k <= 0.0:
        return q, np.asarray(outline_sigma, dtype=float)
    rho = np.clip((q - k) / (1.0 - k), 0.0, 1.0)
    k_sigma = k * math.hypot(params.tyre_width_sigma / params.tyre_width,
                             params.radius_sigma / params.radius_mean)
    sigma = np.hypot(outline_sigma, (1.0 - rho) * k_sigma) / (1.0 - k)
    return rho, sigma


def _mid_plane_shape(q_plane: np.ndarray, rel_sigma: np.ndarray, params: WheelGeometryParams
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The tyre outline's quadratic forms (N, 2, 2) on the plane across the line of sight ->
    the tyre circle's semi-major, |n . d| and its std, and the major axis direction (N, 2).
    rel_sigma: pixel noise / semi-major of each ellipse. The outline's major is the tyre's
    outer diameter in every view; the tread's share is in the minor (mid_plane_axis_ratio)."""
    evals, evecs = np.linalg.eigh(q_plane)  # ascending: the smallest belongs to the major axis
    evals = np.maximum(evals, 1e-300)
    s_major = 1.0 / np.sqrt(evals[:, 0])
    outline_ratio = np.sqrt(evals[:, 0] / evals[:, 1])
    ratio, ratio_sigma = mid_plane_axis_ratio(
        outline_ratio, rel_sigma * np.sqrt(1.0 + outline_ratio ** 2), params)
    return s_major, ratio, ratio_sigma, evecs[:, :, 0]


def heading_candidates(bearing: float, delta: float) -> np.ndarray:
    """The four headings at |heading - bearing| = delta modulo pi (rad, wrapped to (-pi, pi])."""
    return wrap_angle(np.array([bearing + delta, bearing - delta, bearing + math.pi + delta,
                                bearing + math.pi - delta]))


def wrap_angle(a: np.ndarray | float) -> np.ndarray | float:
    """Angles to (-pi, pi]."""
    # A modulo, not arctan2(sin, cos): a quarter of the time on the particle filter's arrays.
    if isinstance(a, (float, int)):
        return math.pi - (math.pi - a) % (2.0 * math.pi)
    return np.pi - np.mod(np.pi - np.asarray(a, dtype=float), 2.0 * np.pi)


def _ellipse_arrays(ellipses: list[Ellipse]) -> np.ndarray:
    return np.array([[e.center_x, e.center_y, e.semi_major, e.semi_minor, e.angle]
                     for e in ellipses], dtype=float).reshape(-1, 5)


def _quadratic_forms(params: np.ndarray) -> np.ndarray:
    """(N, 5) ellipse parameters -> (N, 2, 2) Q with (x - c)^T Q (x - c) = 1 on the ellipse."""
    c, s = np.cos(params[:, 4]), np.sin(params[:, 4])
    ia, ib = 1.0 / params[:, 2] ** 2, 1.0 / params[:, 3] ** 2  # R diag(ia, ib) R^T, written out
    q = np.empty((len(params), 2, 2))
    q[:, 0, 0] = c * c * ia + s * s * ib
    q[:, 1, 1] = s * s * ia + c * c * ib
    q[:, 0, 1] = q[:, 1, 0] = c * s * (ia - ib)
    return q


def _lowest_points(params: np.ndarray) -> np.ndarray:
    """(N, 5) ellipses -> (N, 2) image points of largest y (core.ellipse.ellipse_lowest_point,
    vectorised: y(t) = cy + a s cos t + b c sin t is largest at t = atan2(b c, a s))."""
    c, s = np.cos(params[:, 4]), np.sin(params[:, 4])
    a, b = params[:, 2], params[:, 3]
    t = np.arctan2(b * c, a * s)
    x = params[:, 0] + a * c * np.cos(t) - b * s * np.sin(t)
    y = params[:, 1] + np.sqrt((a * s) ** 2 + (b * c) ** 2)
    return np.stack([x, y], axis=1)


def _cross(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    # np.cross is slow on many tiny rows.
    return np.stack([u[:, 1] * v[:, 2] - u[:, 2] * v[:, 1], u[:, 2] * v[:, 0] - u[:, 0] * v[:, 2],
                     u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0]], axis=1)


def _information_fuse(xa: np.ndarray, pa: np.ndarray, xb: np.ndarray,
                      pb: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    ia, ib = np.linalg.inv(pa), np.linalg.inv(pb)
    p = np.linalg.inv(ia + ib)
    x = (p @ (ia @ xa[..., None] + ib @ xb[..., None]))[..., 0]
    return x, 0.5 * (p + np.swapaxes(p, -1, -2))


def wheels_on_ground(ellipses: list[Ellipse], camera: CameraModel,
                     params: WheelGeometryParams = WheelGeometryParams(),
                     from_box: np.ndarray | None = None,
                     support: np.ndarray | None = None) -> WheelsOnGround:
    """Ground points, covariances and heading cues of the wheels behind the ellipses.

    from_box: (N,) bool, True where the ellipse is a detection box's inscribed one (pixel noise
    box_ellipse_noise_frac of its semi-major, no lean cue). support: (N,) the fitter's support
    of each ellipse (pixel noise grows as it falls, support_noise_px); None: exact outlines
    with ellipse_noise_px of noise (ground truth)."""
    e = _ellipse_arrays(ellipses)
    n = len(e)
    boxed = (np.zeros(n, dtype=bool) if from_box is None
             else np.asarray(from_box, dtype=bool).reshape(-1))
    if len(boxed) != n:
        raise ValueError(f'from_box has {len(boxed)} entries for {n} ellipses')
    backed = (np.ones(n) if support is None
              else np.asarray(support, dtype=float).reshape(-1))
    if len(backed) != n:
        raise ValueError(f'support has {len(backed)} entries for {n} ellipses')
    reason = [''] * n
    finite = np.all(np.isfinite(e), axis=1)
    for i in np.flatnonzero(~finite):
        reason[i] = 'non-finite ellipse parameter'
    safe = np.where(finite[:, None], e, np.array([1.0, 1.0, 10.0, 10.0, 0.0]))
    small = finite & ((safe[:, 3] <= 0.0) | (safe[:, 2] < params.min_semi_major_px))
    for i in np.flatnonzero(small):
        reason[i] = (f'degenerate ellipse (semi-axes {e[i, 2]:.2f}, {e[i, 3]:.2f} px; need '
                     f'minor > 0 and major >= {params.min_semi_major_px} px)')
    safe[small, 2:4] = 10.0
    ok = finite & ~small

    # A box's inscribed ellipse is never trusted more than a fit. place_px: the std of the
    # centre and semi-major, which a fit backed by less of its outline gets less right.
    sigma_px = np.where(boxed, np.maximum(params.box_ellipse_noise_frac * safe[:, 2],
                                          params.ellipse_noise_px), params.ellipse_noise_px)
    missing = np.clip(1.0 - np.where(np.isnan(backed), 0.0, backed), 0.0, 1.0)  # NaN: none
    place_px = np.where(boxed, sigma_px, np.maximum(sigma_px, params.support_noise_px * missing))
    # (a) ground contact of the lowest image point, Jacobian by finite differences (one call).
    lowest = _lowest_points(safe)
    step = 0.5
    probe = np.concatenate([lowest, lowest + [step, 0.0], lowest + [0.0, step]])
    ground, hits = camera.pixel_to_plane(probe, 0.0)
    g0, gu, gv = ground[:n, :2], ground[n:2 * n, :2], ground[2 * n:, :2]
    hit = hits[:n] & hits[n:2 * n] & hits[2 * n:]
    for i in np.flatnonzero(ok & ~hit):
        reason[i] = 'lowest point at or above the horizon: no ground intersection'
    ok &= hit
    jac = np.stack([(gu - g0) / step, (gv - g0) / step], axis=-1)  # (N, 2 ground, 2 pixel)
    # Lowest point = centre + half height: both noisy; pitch shifts v by fy * pitch error.
    pix_cov = np.zeros((n, 2, 2))
    pix_cov[:, 0, 0] = 2.0 * place_px ** 2
    pix_cov[:, 1, 1] = 2.0 * place_px ** 2 + (camera.fy * params.pitch_sigma) ** 2
    contact_cov = jac @ pix_cov @ np.swapaxes(jac, 1, 2) + params.model_sigma ** 2 * np.eye(2)

    # (b) apparent size: pull the image ellipse back onto the plane perpendicular to the ray.
    centres = safe[:, :2]
    d_opt = np.stack([(centres[:, 0] - camera.cx) / camera.fx,
                      (centres[:, 1] - camera.cy) / camera.fy, np.ones(n)], axis=1)
    d_opt /= np.linalg.norm(d_opt, axis=1, keepdims=True)
    r_opt = camera.rotation_base_from_optical  # columns: optical axes in base_link
    up_opt = r_opt.T @ np.array([0.0, 0.0, 1.0])
    m = up_opt[None, :] - (d_opt @ up_opt)[:, None] * d_opt
    m /= np.linalg.norm(m, axis=1, keepdims=True)
    m2 = _cross(d_opt, m)
    # Pinhole Jacobian at unit range along the ray: du = fx / Z (dX - X/Z dZ), Z = d_z.
    xn, yn, dz = d_opt[:, 0] / d_opt[:, 2], d_opt[:, 1] / d_opt[:, 2], d_opt[:, 2]
    # (N, 2 pixel, 2 plane): that Jacobian applied to the plane's axes m and m2.
    axes = np.stack([m, m2], axis=-1)  # (N, 3, 2)
    j2 = np.stack([(camera.fx / dz)[:, None] * (axes[:, 0] - xn[:, None] * axes[:, 2]),
                   (camera.fy / dz)[:, None] * (axes[:, 1] - yn[:, None] * axes[:, 2])], axis=1)
    q_plane = np.swapaxes(j2, 1, 2) @ _quadratic_forms(safe) @ j2
    s_major, ratio, ratio_sigma, major_dir = _mid_plane_shape(
        q_plane, sigma_px / safe[:, 2], params)
    r_mean, r_sigma = params.radius_mean, params.radius_sigma
    dist = r_mean / s_major
    d_base = d_opt @ r_opt.T
    centre_3d = camera.position + dist[:, None] * d_base
    horiz = np.linalg.norm(d_base[:, :2], axis=1)
    bearing_dir = d_base[:, :2] / np.maximum(horiz, 1e-12)[:, None]
    # Range error: diameter prior spread and the semi-major's pixel noise; across: centre noise.
    # The diameter prior's error is the same in every frame of one bicycle: inflate it so a
    # filter averaging frames does not treat it as independent noise.
    rel_sigma = np.hypot(r_sigma / r_mean * math.sqrt(params.size_error_frames),
                         place_px / safe[:, 2])
    along_sigma = dist * horiz * rel_sigma
    across_sigma = dist * place_px / camera.fx
    across_dir = np.stack([-bearing_dir[:, 1], bearing_dir[:, 0]], axis=1)
    size_cov = (along_sigma[:, None, None] ** 2 * bearing_dir[:, :, None] * bearing_dir[:, None, :]
                + across_sigma[:, None, None] ** 2 * across_dir[:, :, None] * across_dir[:, None, :]
                + params.model_sigma ** 2 * np.eye(2))
    size_xy = centre_3d[:, :2]

    xy, cov = _information_fuse(g0, contact_cov, size_xy, size_cov)
    rel = xy - camera.position[:2]
    range_m = np.linalg.norm(rel, axis=1)
    far = ok & (range_m > params.max_range)
    for i in np.flatnonzero(far):
        reason[i] = f'wheel at {range_m[i]:.1f} m, beyond max_range {params.max_range} m'
    ok &= ~far
    # The size estimate sits behind the camera only for nonsense ellipses.
    forward = np.array([math.cos(camera.yaw), math.sin(camera.yaw)])
    behind = ok & ((g0 - camera.position[:2]) @ forward <= 0.0)
    for i in np.flatnonzero(behind):
        reason[i] = 'ground point behind the camera'
    ok &= ~behind

    # Heading cue: |n . d| = cos(elev) |sin(heading - bearing)| (the tread's share taken out).
    cos_elev = horiz
    # arcsin is flat near 90 deg and the ratio is capped at cos(elev), so a linearised std (and
    # the point estimate) would be biased there: use the interval that ratio +- 1 std maps to.
    ce = np.maximum(cos_elev, 1e-9)
    delta_lo = np.arcsin(np.clip((ratio - ratio_sigma) / ce, 0.0, 1.0))
    delta_hi = np.arcsin(np.clip((ratio + ratio_sigma) / ce, 0.0, 1.0))
    delta = 0.5 * (delta_lo + delta_hi)
    delta_sigma = np.maximum(0.5 * (delta_hi - delta_lo), 1e-3)
    bearing = np.arctan2(rel[:, 1], rel[:, 0])
    # Lean cue: the major axis' tilt from the vertical m toward m2 (folded into (-pi/2, pi/2]).
    # An ellipse's orientation is known to about sigma / (a - b) (sigma / a when thin, as the
    # evaluation's noise model): nothing for a near-circle.
    tilt = np.arctan(major_dir[:, 1] / np.where(np.abs(major_dir[:, 0]) < 1e-12, 1e-12,
                                                major_dir[:, 0]))
    tilt_sigma = np.minimum(sigma_px / np.maximum(safe[:, 2] - safe[:, 3], 1e-6), math.pi)
    tilt_sigma[boxed] = np.nan  # a box's inscribed ellipse is upright whatever the lean
    # A circle of normal n seen along d keeps its full-length diameter along n x d. With heading
    # psi and lean phi (+ left), n = cos(phi) (-sin psi, cos psi, 0) - sin(phi) z: the crosses of
    # x, y and -z with d, in the (m, m2) plane, give the tilt of any heading and lean. For an
    # axis e, (e x d) . m = e . (d x m) = e . m2 and (e x d) . m2 = e . (d x m2) = -e . m.
    m_base, m2_base = m @ r_opt.T, m2 @ r_opt.T
    axis_sign = np.array([1.0, 1.0, -1.0])
    lean_basis = np.stack([m2_base * axis_sign, -m_base * axis_sign], -1)

    nan2 = np.full(2, np.nan)
    for arr in (xy, g0, size_xy):
        arr[~ok] = nan2
    for arr in (cov, contact_cov, size_cov):
        arr[~ok] = np.nan
    return WheelsOnGround(valid=ok, xy=xy, cov=cov, contact_xy=g0, contact_cov=contact_cov,
                          size_xy=size_xy, size_cov=size_cov, axis_ratio=ratio,
                          ratio_sigma=ratio_sigma, bearing=bearing,
                          cos_elevation=cos_elev, delta=delta, delta_sigma=delta_sigma,
                          semi_major_px=safe[:, 2], range_m=range_m, tilt=tilt,
                          tilt_sigma=tilt_sigma, lean_basis=lean_basis, reason=reason)
