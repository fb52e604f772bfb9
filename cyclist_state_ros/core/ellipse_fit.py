"""Arc-based ellipse detection (seed thesis section 3.3, after Prasad et al. 2012 and Fornaciari et
al. 2014), in a wheel box or in a whole image. ROS-free: numpy and OpenCV only.

Steps, all vectorised over arcs and candidates:
1. Edges: Gaussian blur, Sobel Gx, Gy, Canny on those derivatives with automatic thresholds (high =
   a percentile of the gradient magnitude, low = a fixed ratio of it).
2. Gradient-sign split: edge pixels with sign(Gx) * sign(Gy) > 0 and < 0 go to two sets (eq. 3.1).
   An ellipse's edge changes sign exactly at its left/right/top/bottom points, so each set's
   8-connected components (edge linking; junction pixels removed so a spoke does not fuse with
   the rim) are arcs lying within one quadrant of their ellipse. Box mode also splits, classifies
   and pairs the arcs a second time in a frame turned by 45 degrees: an upright edge-on wheel's
   long sides have near-horizontal normals, so in the image frame sign(Gy) is noise there and
   they fall apart into crumbs; in the turned frame they stay whole arcs.
3. Convexity (eq. 3.2): whether an arc bulges toward one or the other corner of its bounding box
   (which side of the box diagonal its pixels lie on). With the sign this gives the quadrant class
   I (top right), II (top left), III (bottom left), IV (bottom right). Short and straight arcs go.
4. Arc pairs and triplets from consecutive quadrants under the mutual-position constraints (II
   left of I, III below II, IV right of III, I above IV). Whole image: triplets of two pairs that
   share an arc, each pair's facing ends near each other and each pair fitting one ellipse. Box
   mode: every set of 2-4 arcs (one per quadrant) among the longest few per quadrant.
5. Ellipse estimation: direct least squares (Fitzgibbon, in the numerically stable Halir-Flusser
   form) from per-arc scatter matrices, so a candidate's fit costs one 6x6 sum and a 3x3 eigen
   problem. Each arc's approximate geometric (Sampson) RMS distance to the fit must stay small.
6. Validation: `support` = fraction of the ellipse perimeter (arc-length weighted samples) that has
   an edge pixel within 1 px whose gradient direction agrees with the ellipse normal (within about
   34 degrees) with one polarity all round (inward or outward, whichever backs more).
   Survivors are refined by refitting to all agreeing (sub-pixel) edge pixels near them.
7. Clustering: near-duplicate ellipses (center, axes, angle) keep only the best supported.

8. Box mode first adds candidates from the box itself where the arcs give none backed well
   (best support x box IoU < 0.45: a faint or broken tyre): ellipses whose bounds are the box
   (or 90 % of it) at 15-degree steps of orientation, the 2 best backed within 4 px refined
   onto the edges (4, then 2.5 px), kept only when edges back them in most directions round the
   ellipse (straight poles or a bar never do); from then on they compete like the arc-based ones
   and meet the same support rules, so an empty or cluttered box still gives none.
   Box mode picks one ellipse: ranked by support x IoU of the ellipse's bounds with the box,
   over (1 + RESIDUAL_WEIGHT x RMS residual) so that the tighter of two alike-backed fits wins;
   then the tyre, not the rim: the largest well-supported ellipse concentric with the
   best (same centre and angle, 4-40 % larger, both semi-axes grown alike: a tyre's
   cross-section is round), and if the pick is still bright inside and
   dark just outside (a rim inside a dark tyre), an outward search along its normals for the
   tyre's outer edge on the smoothed image (Canny often misses dark rubber on a dark road).
   Then the box as a prior (a wheel box is tight around the tyre): a pick still clearly smaller
   than the box (a rim) grows to the concentric outline with the strongest opposite-polarity
   step across it, within the box; where no such step exists and the pick spans < 80 % of the
   box, the known rim / tyre radius ratio of bicycle wheels sets the growth, at half its support.
   A thin pick (axis ratio < 0.3: a tyre seen near edge-on) is refitted as a torus outline, the
   tube-centre ellipse grown by the tube radius, by orthogonal distance to the agreeing edge
   pixels (its least-squares ellipse is too long; thin candidates that overshoot the box are
   refitted so before the box checks too). An
   upright edge-on pick spanning < 70 % of the box height (a leg hides the rest) is lengthened
   along its major axis to the box's top and bottom, its support scaled by the span.
   Candidates more than 20 % wider or taller than the box are not taken.
   None, with the reason, when nothing is supported well enough: min_support, or 0.75 x
   min_support for a candidate whose bounds match the box (IoU >= 0.7; a faint tyre).

Box mode (`fit_wheel_ellipse`) works on the box plus a margin, resized so that its longer side is
`work_size` px (small crops are upscaled; thin edge-on boxes keep their short side >= work_size/3).
Whole-image mode (`detect_ellipses`) uses EllipseFitParams.full_image() unless told otherwise.
Angles follow core.types.Ellipse: major axis from image +x toward +y, in [0, pi). Coordinates are
0-based pixel centres (OpenCV / numpy).
"""
from __future__ import annotations

from dataclasses import dataclass, fields
from functools import lru_cache
import math
from typing import Sequence

import cv2
import numpy as np

from cyclist_state_ros.core.camera import rescale_pixel_coords
from cyclist_state_ros.core.types import Ellipse, WheelDetection, WheelEllipse

ENCODINGS = ('mono8', 'bgr8', 'rgb8')
_N_BINS = 16                      # gradient-direction bins (over 2 pi) for validation
_NEIGHBOUR_BINS = np.array([(1 << k) | (1 << (k + 1) % _N_BINS) | (1 << (k - 1) % _N_BINS)
                            for k in range(_N_BINS)], np.uint16)  # bits of bins k-1..k+1
_MIN_HIGH_THRESHOLD = 24.0        # Canny high threshold floor (Sobel units): no edges from noise
_STRAIGHTNESS_MIN = 0.04          # convexity |offset| / box area below this: a straight segment
# Box mode ranking: support x IoU of the ellipse's bounds with the box. Detector boxes are
# trained on tyre outer contours, so the box itself is strong evidence (renderer crops: F 0.783
# with 0.25 + 0.75 x IoU, 0.797 with IoU, 0.780 with IoU^2; loose boxes keep IoU^2 from paying).
# Box mode: candidates whose bounds are wider or taller than the box by more than this factor are
# not the tyre the box was drawn around (frame, rider's leg, shadow); 1.2 still lets a box cut off
# a sixth of the wheel. Renderer crops: F 0.805 without the cap, 0.815 with 1.2, 0.819 with 1.15.
MAX_BOX_OVERSHOOT = 1.2
# Box mode: the smallest wheel box the issue asks for (px tall); box_outline_ellipse's floor.
MIN_WHEEL_BOX_PX = 16.0
# After refinement the box-mode score is support x IoU / (1 + RESIDUAL_WEIGHT x RMS residual in
# working px): of two candidates backed alike, the one lying tighter on its edges wins (a tyre
# contour, not a blurred mix of tyre, rim and leg edges). Renderer crops of synth seeds 200 and
# 400 (tuning): F 0.865 / 0.809 without, 0.878 / 0.809 with 1, 0.884 / 0.809 with 2 and 4.
RESIDUAL_WEIGHT = 2.0
# A refined candidate whose bounds match the box (IoU >= BOX_MATCH_IOU) is accepted with
# BOX_MATCH_SUPPORT_FACTOR x min_support: a faint tyre (grey rubber on grey road, Canny keeps
# a third of its edge) that fills the detector's box is still the wheel. Renderer crops, seeds
# 400 / 200 (tuning): F 0.809 / 0.884 without; 0.816 / 0.895 with IoU 0.7 and support 0.3-0.35
# (0.8: 0.813 / 0.895; 0.6: 0.818 / 0.895).
BOX_MATCH_IOU = 0.7
BOX_MATCH_SUPPORT_FACTOR = 0.75
# Box mode refines (and then ranks) this many distinct best candidates; renderer crops (seeds
# 200, 400) score the same with 4, 6, 8 and 12, and each fewer saves refinement time.
N_REFINED = 6
# A concentric larger ellipse (tyre outside the rim) wins with this fraction of the best support:
# the tyre's outer edge is often weaker (dark rubber on dark road) than the tyre/rim edge.
OUTER_MIN_RELATIVE_SUPPORT = 0.65
# Outward tyre search: least rise (gray levels / px) that counts as the tyre's outer edge on a ray,
# and the least fraction of rays that must find it on one ellipse.
OUTER_MIN_RISE = 2.0
OUTER_MIN_RAYS = 0.4
# A pick whose bounds span less than this fraction of the box (in both directions) is taken for
# the rim: a detector's wheel box is tight around the tyre, and bicycle rims are 0.82-0.9 of the
# tyre's outer radius (renderer: 0.83-0.91). Then outlines grown by 6-45 % of its semi-major along
# both axes (_tyre_minor) are tried for the tyre's outer edge; without one, the typical rim / tyre
# ratio sets the growth, and its support is multiplied by RIM_INFERRED_SUPPORT. Growing both axes
# alike rather than scaling (renderer crops, tuning: F 0.852 -> 0.863, edge-on 72 -> 77 of 133
# right; held out 0.835 -> 0.838, 334 crops; own wheel drawer 0.968 -> 0.978).
RIM_MAX_BOX_FILL = 0.8
# Up to this fill, a pick that is brighter inside than outside (a rim) is also searched for the
# tyre's edge, but only an edge found in the image grows it.
RIM_MAX_BOX_FILL_EDGE = 0.93
# Least median step (gray levels / px, on the smoothed working image) across a grown copy's
# perimeter that counts as the tyre's outer edge.
GROW_MIN_STEP = 1.5
# Edge-on picks (axis ratio below EDGE_ON_MAX_RATIO, major axis within EDGE_ON_MAX_LEAN rad of
# vertical) spanning less than EDGE_ON_MIN_SPAN of the box height are lengthened to the box.
EDGE_ON_MAX_RATIO = 0.35
EDGE_ON_MAX_LEAN = 0.5
EDGE_ON_MIN_SPAN = 0.7
# Box family (_with_box_family): when no arc-based candidate is backed well in the box (best
# support x box IoU < BOX_FAMILY_BELOW), ellipses whose bounds are the box (shrunk by each of
# BOX_FAMILY_SCALES, BOX_FAMILY_ANGLES angles over [0, pi / 2): the ellipse found at angle th is
# also the one at th + pi / 2, its axes swapped) are tried too: the BOX_FAMILY_KEEP best backed
# within BOX_FAMILY_TOLS[0] px are refined onto the edges with each tolerance in turn and kept
# when >= BOX_FAMILY_MIN_COVERAGE of the 16 normal-direction sectors are each
# >= SECTOR_MIN_BACKED backed. Renderer crops, synth seeds 200 + 400 (tuning): F 0.844
# without the family, 0.865 with it; without the coverage rule 0.864, but two straight poles
# then back a thin box's inscribed ellipse. Coverage 0.375 / 0.4375 / 0.5 / 0.5625 / 0.625:
# F 0.865 / 0.864 / 0.865 / 0.865 / 0.863, and of 200 random clutter boxes (lines, poles,
# rectangles; 4 falsely fitted without the family) 5 / 5 / 4 / 4 / 4 falsely fitted; 8
# sectors at 0.625 / 0.75: 0.856 / 0.859; sector backing 0.5: 0.863. Earlier choices (8
# sectors): below 0.35 / 0.4 / 0.45 / 0.5 / 0.55: 0.856 / 0.854 / 0.859 / 0.859 / 0.859 (the
# lower, the fewer boxes pay for it); scales (0.8, 0.9, 1) 0.854, (0.85, 1) 0.847; 8 angles
# 0.840; one tolerance (4 px) 0.854, (5, 2) 0.867; keep 1 or 2: 0.856. These were measured with
# angles over [0, pi), so every member twice: 12 and 8 angles there are 6 and 4 here, keep 3 there
# is keep 2 here, keep 1 or 2 there keep 1 here.
BOX_FAMILY_BELOW = 0.45
BOX_FAMILY_SCALES = (0.9, 1.0)
BOX_FAMILY_ANGLES = 6
BOX_FAMILY_KEEP = 2
BOX_FAMILY_TOLS = (4.0, 2.5)
BOX_FAMILY_MIN_COVERAGE = 0.5625
# A thin box (short side <= BOX_FAMILY_TILT_MAX_RATIO of the long one) has inscribed ellipses
# only within a few degrees of its long axis, between the angle grid's points: there the family
# also holds the ones tilted from that axis by each fraction in BOX_FAMILY_TILTS of the largest
# tilt possible (a leaning rider's edge-on tyre; the grid gave only the upright one). Renderer
# crops, the three tuning sets (686): edge-on fits right 111 -> 120 of 222, side views 441 both;
# 600 random boxes on the 16 real road images, half of them thin: 38 -> 39 false fits.
BOX_FAMILY_TILT_MAX_RATIO = 0.35
BOX_FAMILY_TILTS = (0.4, 0.6, 0.75, 0.85, 0.92)
SECTOR_MIN_BACKED = 0.25
RIM_TO_TYRE_SCALES = (1.06, 1.45)
RIM_TO_TYRE_RATIO = 0.87
RIM_INFERRED_SUPPORT = 0.5
# Tyre outline refit (_fit_tyre_outline) of picks thinner than OUTLINE_MAX_RATIO: edge pixels
# within OUTLINE_TOL px (working image) whose gradient is within acos(OUTLINE_MIN_ALIGNMENT) of
# the outline's normal. Renderer crops (tuning): F 0.863 -> 0.868 (edge-on 77 -> 79 of 133
# right) against the straight-band extents it replaces; applied below 0.35, one side view
# fewer; own wheel drawer 0.978 -> 0.982; clean leaning edge-on tyres (lean 0.05-0.25 rad)
# overlap 0.87-0.99 (the band extents: 0.75-0.83 or refused).
OUTLINE_MAX_RATIO = 0.3
OUTLINE_TOL = 1.5
OUTLINE_TIP_REACH = 0.3
OUTLINE_MIN_ALIGNMENT = 0.7
OUTLINE_MIN_PIXELS = 12
OUTLINE_ITERATIONS = 12
FOOT_GRID = 33  # parameter samples per quadrant that start each foot point's Newton steps
FOOT_NEWTON_STEPS = 3
_FOOT_COS = np.cos(np.linspace(0.0, math.pi / 2, FOOT_GRID))
_FOOT_SIN = np.sin(np.linspace(0.0, math.pi / 2, FOOT_GRID))
OUTLINE_MAX_REFITS = 8  # overshooting thin candidates refitted per stage (_outlines_within_box)


@dataclass
class EllipseFitParams:
    """The detector's few parameters. RANGES gives each one's allowed (min, max)."""

    canny_percentile: float = 70.0
    """Canny high threshold = this percentile of the gradient magnitude (low = 0.4 x high)."""
    blur_sigma: float = 1.0
    """Gaussian blur before the derivatives, px (of the working image)."""
    min_arc_length: int = 8
    """Arcs with fewer edge pixels are dropped (working-image px)."""
    max_arc_residual: float = 1.2
    """An arc may lie at most this RMS distance (px) from its candidate ellipse."""
    min_support: float = 0.45
    """Ellipses less supported than this are rejected; in box mode: 'no good ellipse'."""
    min_axis_ratio: float = 0.05
    """Smallest semi-minor / semi-major accepted (a tyre edge-on: tread / diameter, 0.04-0.12)."""
    max_residual: float = 1.5
    """Largest RMS distance (px of the working image, sub-pixel edges) of an ellipse's backing
    edge pixels from it; box mode refines with 1.5 px tolerance, so 1.5 leaves it off there."""
    work_size: int = 96
    """Box mode: the crop's longer side is resized to this many px (small crops are upscaled)."""
    box_margin: float = 0.2
    """Box mode: fraction of the box width/height added on each side (boxes may cut the wheel)."""
    max_arcs_per_quadrant: int = 3
    """Box mode: only the longest arcs of each quadrant class (in each of the two frames) are
    combined."""
    box_fallback_max_ratio: float = 0.35
    """Box mode: a box at least MIN_WHEEL_BOX_PX tall and narrower than this (width / height)
    that no ellipse fits is reported as its inscribed ellipse with support 0 (an edge-on
    wheel's band often has no edge along most of it); 0: never."""

    RANGES = {
        'canny_percentile': (50.0, 99.0),
        'blur_sigma': (0.0, 4.0),
        'min_arc_length': (3, 200),
        'max_arc_residual': (0.3, 5.0),
        'min_support': (0.05, 1.0),
        'min_axis_ratio': (0.02, 1.0),
        'max_residual': (0.05, 5.0),
        'work_size': (32, 512),
        'box_margin': (0.0, 1.0),
        'max_arcs_per_quadrant': (1, 16),
        'box_fallback_max_ratio': (0.0, 1.0),
    }

    def __post_init__(self) -> None:
        self.validate()

    @classmethod
    def full_image(cls, **overrides) -> 'EllipseFitParams':
        """Defaults for whole-image detection of complete ellipses (the benchmark protocol): an
        ellipse must be backed along most of its perimeter, unlike a wheel crossed by a leg."""
        # Whole images carry much more texture than a wheel box: only the strongest 10 % of
        # gradients become edges (wheel boxes: 30 %), an ellipse must be backed along most of its
        # perimeter, and tightly (ragged texture "ellipses" fit their edges at > 0.5 px RMS,
        # object outlines at 0.1-0.45). Chosen on ../shared/data/ellipse_bench (the benchmark).
        values = {'min_support': 0.85, 'canny_percentile': 90.0, 'max_residual': 0.5}
        values.update(overrides)
        return cls(**values)

    def validate(self) -> None:
        for f in fields(self):
            low, high = self.RANGES[f.name]
            value = getattr(self, f.name)
            if not (low <= value <= high):
                raise ValueError(f'ellipse fit parameter {f.name}={value!r} is outside '
                                 f'[{low}, {high}]')

    @classmethod
    def descriptions(cls) -> dict[str, str]:
        """Parameter name -> one-line description (the attribute docstrings above)."""
        return dict(_PARAM_DOCS)


_PARAM_DOCS = {
    'canny_percentile': 'Canny high threshold = this percentile of gradient magnitude (low 0.4x)',
    'blur_sigma': 'Gaussian blur sigma before the derivatives (working-image px)',
    'min_arc_length': 'arcs with fewer edge pixels are dropped (working-image px)',
    'max_arc_residual': 'largest RMS distance (px) of an arc from its candidate ellipse',
    'min_support': 'smallest fraction of the perimeter backed by edges; below: no good ellipse',
    'min_axis_ratio': 'smallest semi-minor / semi-major accepted (edge-on tyre 0.04-0.12)',
    'max_residual': 'largest RMS distance (px) of the edge pixels backing an ellipse from it',
    'work_size': 'box mode: crop longer side resized to this many px (small crops upscaled)',
    'box_margin': 'box mode: fraction of the box size added on each side',
    'max_arcs_per_quadrant': 'box mode: the longest arcs per quadrant class (per frame) combined',
    'box_fallback_max_ratio': 'box mode: an unfitted box narrower than this (w / h) is reported '
                              'as its inscribed ellipse, support 0 (0: never)',
}


@dataclass
class BoxFit:
    """Result for one box: the ellipse (or None) and, when None, why."""

    ellipse: WheelEllipse | None
    reason: str = ''
    n_arcs: int = 0
    n_candidates: int = 0


# ---------------------------------------------------------------------------------------------
# Image preparation

def to_gray(image: np.ndarray, encoding: str | None = None) -> np.ndarray:
    """uint8 gray image from mono8 (H, W) / (H, W, 1) or bgr8 / rgb8 (H, W, 3) arrays."""
    if not isinstance(image, np.ndarray):
        raise ValueError(f'image must be a numpy array, got {type(image).__name__}')
    if image.ndim == 3 and image.shape[2] == 1:
        image = image[:, :, 0]
    if image.ndim == 2:
        if encoding not in (None, 'mono8'):
            raise ValueError(f'image of shape {image.shape} does not match encoding {encoding!r}')
        gray = image
    elif image.ndim == 3 and image.shape[2] == 3:
        encoding = encoding or 'bgr8'
        if encoding not in ('bgr8', 'rgb8'):
            raise ValueError(f'image of shape {image.shape} does not match encoding {encoding!r}')
        image = np.ascontiguousarray(image)
        if image.dtype != np.uint8:
            raise ValueError(f'image dtype must be uint8, got {image.dtype}')
        code = cv2.COLOR_BGR2GRAY if encoding == 'bgr8' else cv2.COLOR_RGB2GRAY
        gray = cv2.cvtColor(image, code)
    else:
        raise ValueError(f'image must be (H, W), (H, W, 1) or (H, W, 3), got shape {image.shape}')
    if gray.dtype != np.uint8:
        raise ValueError(f'image dtype must be uint8, got {gray.dtype}')
    return np.ascontiguousarray(gray)


# ---------------------------------------------------------------------------------------------
# Edges and arcs

@dataclass
class _Edges:
    edges: np.ndarray          # uint8 0/1 Canny map
    dx: np.ndarray             # int16 Sobel derivatives
    dy: np.ndarray
    magnitude: np.ndarray      # float32 gradient magnitude
    orient_bin: np.ndarray     # int8 gradient direction bin (over 2 pi) at every pixel
    support_maps: np.ndarray   # (H, W) uint16, bit k: an edge of bin k-1..k+1 within 1 px
    smooth: np.ndarray         # the blurred gray image the derivatives come from
    pixels: tuple[np.ndarray, np.ndarray] | None = None   # _edge_pixels, computed once


def _edges(gray: np.ndarray, params: EllipseFitParams) -> _Edges:
    if params.blur_sigma > 0.0:
        gray = cv2.GaussianBlur(gray, (0, 0), params.blur_sigma)
    dx = cv2.Sobel(gray, cv2.CV_16S, 1, 0, ksize=3)
    dy = cv2.Sobel(gray, cv2.CV_16S, 0, 1, ksize=3)
    fx, fy = dx.astype(np.float32), dy.astype(np.float32)
    magnitude = cv2.magnitude(fx, fy)
    # The percentile as an order statistic (np.partition: no full sort, no interpolation).
    flat = magnitude.ravel()
    rank = int(round(params.canny_percentile / 100.0 * (flat.size - 1)))
    high = max(float(np.partition(flat, rank)[rank]), _MIN_HIGH_THRESHOLD)
    edges = cv2.Canny(dx, dy, 0.4 * high, high, L2gradient=True)
    edges = (edges > 0).astype(np.uint8)
    phase = cv2.phase(fx, fy)                  # [0, 2 pi), ~0.3 degree accuracy
    orient_bin = (phase * np.float32(_N_BINS / (2 * np.pi))).astype(np.int8) % _N_BINS
    return _Edges(edges, dx, dy, magnitude, orient_bin, _support_maps(edges, orient_bin), gray)


def _support_maps(edges: np.ndarray, orient_bin: np.ndarray) -> np.ndarray:
    """(H, W) uint16, bit k: an edge pixel of direction bin k-1..k+1 within 1 px. One word per
    pixel, not N_BINS boolean maps: a perimeter sample is looked up with one gather."""
    return _dilate_bits(np.where(edges > 0, _NEIGHBOUR_BINS[orient_bin], 0).astype(np.uint16), 1)


def _dilate_bits(bits: np.ndarray, radius: int) -> np.ndarray:
    """Bitwise OR of each pixel's (2 radius + 1)^2 square neighbourhood (nothing beyond the
    border), in two separable passes."""
    h, w = bits.shape
    padded = np.zeros((h, w + 2 * radius), bits.dtype)
    padded[:, radius:radius + w] = bits
    rows = padded[:, :w].copy()
    for shift in range(1, 2 * radius + 1):
        rows |= padded[:, shift:shift + w]
    padded = np.zeros((h + 2 * radius, w), bits.dtype)
    padded[radius:radius + h] = rows
    out = padded[:h].copy()
    for shift in range(1, 2 * radius + 1):
        out |= padded[shift:shift + h]
    return out


@dataclass
class _Arcs:
    quadrant: np.ndarray       # (n,) 0..3 for I..IV
    bbox: np.ndarray           # (n, 4) x_min, y_min, x_max, y_max (px)
    length: np.ndarray         # (n,) edge pixels
    mean: np.ndarray           # (n, 2)
    scatter: np.ndarray        # (n+1, 6, 6) normalised design scatter; last row zeros (padding)
    grad_scatter: np.ndarray   # (n+1, 6, 6) scatter of the conic's gradient rows
    origin: tuple[float, float]
    scale: float               # normalised = (pixel - origin) / scale


_UPPER = np.triu_indices(6)                 # the distinct entries of a symmetric 6x6


def _design(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    return np.stack([u * u, u * v, v * v, u, v, np.ones_like(u)], axis=1)


def _ring_runs_table() -> np.ndarray:
    """Runs of set pixels around the 8-neighbour ring, for each of the 256 ring patterns (bit k
    = ring position k, clockwise from the top)."""
    code = np.arange(256)
    bits = [(code >> k) & 1 for k in range(8)]
    return sum((bits[k] == 0) & (bits[(k + 1) % 8] == 1) for k in range(8)).astype(np.uint8)


_RING_RUNS = _ring_runs_table()
_JUNCTION_CODE = _RING_RUNS >= 3
# Ring position k's weight 2^k at its offset from the centre (top, top-right, ..., top-left).
_RING_KERNEL = np.array([[128, 1, 2], [64, 0, 4], [32, 16, 8]], np.float32)


def _run_starts(sorted_labels: np.ndarray) -> np.ndarray:
    """Where each run of equal labels starts in a sorted label array (np.r_ costs more)."""
    return np.concatenate(([0], np.flatnonzero(np.diff(sorted_labels)) + 1))


def _junctions(mask: np.ndarray) -> np.ndarray:
    """Pixels where >= 3 branches meet: >= 3 runs of set pixels around their 8-neighbour ring.

    Counting runs (not neighbours) leaves the 4-connected staircases of Canny lines intact. The
    ring pattern is one 3x3 correlation (one bit per neighbour), its run count a table look-up.
    """
    set_pixels = mask > 0
    # The code is an exact integer 0-255: an 8-bit output loses nothing.
    code = cv2.filter2D(set_pixels.view(np.uint8), cv2.CV_8U, _RING_KERNEL,
                        borderType=cv2.BORDER_CONSTANT)
    return _JUNCTION_CODE[code] & set_pixels


def _arcs(e: _Edges, params: EllipseFitParams, diagonal: bool = False) -> _Arcs:
    """Arcs of the edge map. diagonal=True splits, classifies and orders them in a frame turned
    by 45 degrees (u = (x + y) / sqrt 2, v = (y - x) / sqrt 2): there an upright edge-on
    ellipse's long sides, whose normals are near horizontal (so sign(Gy) is noise in the image
    frame and they break into crumbs), lie inside one quadrant and stay whole."""
    h, w = e.edges.shape
    gx, gy = e.dx.astype(np.int32), e.dy.astype(np.int32)
    sign = np.sign((gx + gy) * (gy - gx)) if diagonal else np.sign(gx * gy)
    # Both sign classes in one image, the negative one below the positive one with a zero row
    # between, so one junction pass and one labelling serve both.
    edge = e.edges > 0
    mask = np.zeros((2 * h + 1, w), np.uint8)
    mask[:h] = edge & (sign > 0)
    mask[h + 1:] = edge & (sign < 0)
    # Junctions split arcs from spokes, frames and texture that touch them.
    mask[_junctions(mask)] = 0
    n_total, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8,
                                                                 ltype=cv2.CV_32S)
    n_total -= 1
    origin = (w / 2.0, h / 2.0)
    scale = max(w, h) / 2.0
    empty = _Arcs(np.zeros(0, int), np.zeros((0, 4)), np.zeros(0, int), np.zeros((0, 2)),
                  np.zeros((1, 6, 6)), np.zeros((1, 6, 6)), origin, scale)
    if n_total == 0:
        return empty
    ys, xs = np.nonzero(mask)                 # where labels > 0 (uint8: faster to scan)
    lab = labels[ys, xs] - 1
    below = ys > h
    ys = np.where(below, ys - (h + 1), ys)
    stats = stats[1:].astype(float)
    stats[:, cv2.CC_STAT_TOP] -= np.where(stats[:, cv2.CC_STAT_TOP] > h, h + 1, 0)
    length = stats[:, cv2.CC_STAT_AREA].astype(int)
    keep = length >= params.min_arc_length
    safe = np.maximum(length, 1)
    if diagonal:
        # Bounds and means in the turned frame (every label has >= 1 pixel).
        fx, fy = (xs + ys) / math.sqrt(2.0), (ys - xs) / math.sqrt(2.0)
        by_label = np.argsort(lab, kind='stable')
        starts = _run_starts(lab[by_label])
        x_min = np.minimum.reduceat(fx[by_label], starts)
        x_max = np.maximum.reduceat(fx[by_label], starts)
        y_min = np.minimum.reduceat(fy[by_label], starts)
        y_max = np.maximum.reduceat(fy[by_label], starts)
    else:
        fx, fy = xs, ys
        x_min, y_min = stats[:, cv2.CC_STAT_LEFT], stats[:, cv2.CC_STAT_TOP]
        x_max = x_min + stats[:, cv2.CC_STAT_WIDTH] - 1
        y_max = y_min + stats[:, cv2.CC_STAT_HEIGHT] - 1
    mx = np.bincount(lab, fx, minlength=n_total) / safe
    my = np.bincount(lab, fy, minlength=n_total) / safe
    bw, bh = x_max - x_min, y_max - y_min
    keep &= (bw >= 1) & (bh >= 1)
    arc_sign = np.zeros(n_total, int)
    arc_sign[lab] = sign[ys, xs]
    # Convexity: offset of the mean point from the box diagonal joining the arc's ends.
    with np.errstate(invalid='ignore', divide='ignore'):
        neg_offset = (bw * (my - y_min) - bh * (mx - x_min)) / (bw * bh)    # I: < 0, III: > 0
        pos_offset = (bw * (my - y_max) + bh * (mx - x_min)) / (bw * bh)    # II: < 0, IV: > 0
    offset = np.where(arc_sign < 0, neg_offset, pos_offset)
    keep &= np.abs(offset) >= _STRAIGHTNESS_MIN
    quadrant = np.where(arc_sign < 0, np.where(offset < 0, 0, 2), np.where(offset < 0, 1, 3))
    idx = np.nonzero(keep)[0]
    if idx.size == 0:
        return empty
    remap = np.full(n_total, -1)
    remap[idx] = np.arange(idx.size)
    sel = remap[lab] >= 0
    xs, ys, lab = xs[sel], ys[sel], remap[lab[sel]]
    order = np.argsort(lab, kind='stable')
    xs, ys, lab = xs[order], ys[order], lab[order]
    u = (xs - origin[0]) / scale
    v = (ys - origin[1]) / scale
    d = _design(u, v)
    starts = _run_starts(lab)
    n = idx.size
    # Per arc, the sums of d d^T over its pixels: the 21 distinct products, mirrored.
    rows, cols = _UPPER
    upper = np.add.reduceat(d[:, rows] * d[:, cols], starts, axis=0)
    scatter = np.zeros((n + 1, 6, 6))
    scatter[:n, rows, cols] = upper
    scatter[:n, cols, rows] = upper
    return _Arcs(quadrant[idx], np.stack([x_min, y_min, x_max, y_max], 1)[idx], length[idx],
                 np.stack([mx, my], 1)[idx], scatter, _gradient_scatter(scatter), origin, scale)


def _gradient_scatter(scatter: np.ndarray) -> np.ndarray:
    """(k, 6, 6) sums of gu gu^T + gv gv^T over each arc's points, where gu = d(design)/du =
    (2u, v, 0, 1, 0, 0) and gv = (0, u, 2v, 0, 1, 0): every entry is one of the sums of u^2, uv,
    v^2, u, v, 1 that the design scatter's last column already holds."""
    suu, suv, svv, su, sv, n = (scatter[:, k, 5] for k in range(6))
    grad = np.zeros_like(scatter)
    grad[:, 0, 0] = 4 * suu
    grad[:, 0, 1] = grad[:, 1, 0] = 2 * suv
    grad[:, 0, 3] = grad[:, 3, 0] = 2 * su
    grad[:, 1, 1] = suu + svv
    grad[:, 1, 2] = grad[:, 2, 1] = 2 * suv
    grad[:, 1, 3] = grad[:, 3, 1] = sv
    grad[:, 1, 4] = grad[:, 4, 1] = su
    grad[:, 2, 2] = 4 * svv
    grad[:, 2, 4] = grad[:, 4, 2] = 2 * sv
    grad[:, 3, 3] = grad[:, 4, 4] = n
    return grad


# ---------------------------------------------------------------------------------------------
# Candidates: sets of arcs, one per quadrant (-1 = none)

def _position_ok(arcs: _Arcs, combos: np.ndarray, tol: float) -> np.ndarray:
    """Mutual-position constraints between arcs of consecutive quadrants (and opposite ones)."""
    ok = np.ones(len(combos), bool)
    b = np.vstack([arcs.bbox, np.full((1, 4), np.nan)])
    m = np.vstack([arcs.mean, np.full((1, 2), np.nan)])
    q = [combos[:, k] for k in range(4)]
    has = [c >= 0 for c in q]
    rules = [
        (0, 1, lambda i, j: b[j, 2] <= b[i, 0] + tol),      # II left of I
        (1, 2, lambda i, j: b[j, 1] >= b[i, 3] - tol),      # III below II
        (2, 3, lambda i, j: b[j, 0] >= b[i, 2] - tol),      # IV right of III
        (3, 0, lambda i, j: b[j, 3] <= b[i, 1] + tol),      # I above IV
        (0, 2, lambda i, j: (m[j, 0] < m[i, 0]) & (m[j, 1] > m[i, 1])),   # III left-below I
        (1, 3, lambda i, j: (m[j, 0] > m[i, 0]) & (m[j, 1] > m[i, 1])),   # IV right-below II
    ]
    for qi, qj, rule in rules:
        both = has[qi] & has[qj]
        if both.any():
            ok[both] &= rule(q[qi][both], q[qj][both])
    return ok


# Per quadrant: which bbox corners are the arc's ends toward the next (k+1) and previous (k-1)
# quadrant, as (x column, y column) indices into (x_min, y_min, x_max, y_max).
_END_TOWARD_NEXT = {0: (0, 1), 1: (0, 3), 2: (2, 3), 3: (2, 1)}
_END_TOWARD_PREV = {0: (2, 3), 1: (2, 1), 2: (0, 1), 3: (0, 3)}


def _gap_ok(arcs: _Arcs, ia: np.ndarray, ib: np.ndarray, qa: int, factor: float) -> np.ndarray:
    """Arcs of consecutive quadrants qa, qa+1 of one ellipse meet at its extremal point: the gap
    between their facing ends may be at most factor x (sum of their sizes) (occlusions)."""
    cxa, cya = _END_TOWARD_NEXT[qa]
    cxb, cyb = _END_TOWARD_PREV[(qa + 1) % 4]
    b = arcs.bbox
    gap = np.hypot(b[ia, cxa] - b[ib, cxb], b[ia, cya] - b[ib, cyb])
    size_a = np.maximum(b[ia, 2] - b[ia, 0], b[ia, 3] - b[ia, 1])
    size_b = np.maximum(b[ib, 2] - b[ib, 0], b[ib, 3] - b[ib, 1])
    return gap <= factor * (size_a + size_b) + 2.0


def _box_combos(arcs: _Arcs, params: EllipseFitParams, tol: float) -> np.ndarray:
    """Every set of <= 1 arc per quadrant (>= 2 arcs) among the longest per quadrant."""
    options = []
    for quad in range(4):
        members = np.nonzero(arcs.quadrant == quad)[0]
        members = members[np.argsort(-arcs.length[members], kind='stable')]
        options.append(np.append(members[:params.max_arcs_per_quadrant], -1))
    grid = np.stack(np.meshgrid(*options, indexing='ij'), axis=-1).reshape(-1, 4)
    grid = grid[(grid >= 0).sum(1) >= 2]
    return grid[_position_ok(arcs, grid, tol)]


def _full_combos(arcs: _Arcs, params: EllipseFitParams, tol: float) -> np.ndarray:
    """Pairs of consecutive-quadrant arcs that fit one ellipse, joined into triplets."""
    by_quad = [np.nonzero(arcs.quadrant == q)[0] for q in range(4)]
    pair_sets = []
    for qa in range(4):
        qb = (qa + 1) % 4
        ia, ib = np.meshgrid(by_quad[qa], by_quad[qb], indexing='ij')
        ia, ib = ia.ravel(), ib.ravel()
        near = _gap_ok(arcs, ia, ib, qa, factor=0.5)
        combos = np.full((int(near.sum()), 4), -1)
        combos[:, qa], combos[:, qb] = ia[near], ib[near]
        combos = combos[_position_ok(arcs, combos, tol)]
        if len(combos):
            conic, ok = _fit(arcs, combos)
            ok &= _arc_residual_ok(arcs, combos, conic, params)
            combos = combos[ok]
        pair_sets.append(combos)
    triplets = []
    for qa in range(4):
        # Pairs (qa, qa+1) and (qa+1, qa+2) sharing the qa+1 arc.
        qm, qb = (qa + 1) % 4, (qa + 2) % 4
        first, second = pair_sets[qa], pair_sets[qm]
        if not len(first) or not len(second):
            continue
        shared = np.intersect1d(first[:, qm], second[:, qm])
        for arc in shared:
            left = first[first[:, qm] == arc][:, qa]
            right = second[second[:, qm] == arc][:, qb]
            la, rb = np.meshgrid(left, right, indexing='ij')
            combos = np.full((la.size, 4), -1)
            combos[:, qa], combos[:, qm], combos[:, qb] = la.ravel(), arc, rb.ravel()
            triplets.append(combos)
    parts = triplets
    if not parts:
        return np.zeros((0, 4), int)
    combos = np.vstack(parts)
    return combos[_position_ok(arcs, combos, tol)]


# ---------------------------------------------------------------------------------------------
# Direct least-squares fitting (Halir-Flusser), batched

_LAPACK_MAX_BATCH = 16          # _eigenvectors_3x3: up to this many matrices, LAPACK eig
_C1_INV = np.array([[0.0, 0.0, 0.5], [0.0, -1.0, 0.0], [0.5, 0.0, 0.0]])


def _fit_scatter(s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(k, 6, 6) scatter matrices -> (k, 6) ellipse-constrained conics and a validity mask."""
    s1, s2, s3 = s[:, :3, :3], s[:, :3, 3:], s[:, 3:, 3:]
    ridge = 1e-10 * (np.trace(s3, axis1=1, axis2=2)[:, None, None] + 1e-12) * np.eye(3)
    t = -np.linalg.solve(s3 + ridge, np.transpose(s2, (0, 2, 1)))
    m = _C1_INV @ (s1 + s2 @ t)
    evecs, real = _eigenvectors_3x3(m)
    cond = 4.0 * evecs[:, 0, :] * evecs[:, 2, :] - evecs[:, 1, :] ** 2
    cond = np.where(real, cond, -np.inf)
    best = np.argmax(cond, axis=1)
    ok = cond[np.arange(len(s)), best] > 0.0
    a1 = evecs[np.arange(len(s)), :, best]
    a2 = (t @ a1[:, :, None])[:, :, 0]
    conic = np.concatenate([a1, a2], axis=1)
    ok &= np.all(np.isfinite(conic), axis=1)
    return conic, ok


def _eigenvectors_3x3(m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eigenvectors (columns) of a stack of real 3x3 matrices and whether each eigenvalue is real.

    Closed form (characteristic cubic by Cardano in complex arithmetic, eigenvectors as the
    largest cross product of two rows of M - lambda I): several times faster than a batched
    LAPACK eig for the thousands of tiny problems the candidate fits pose. A handful of
    matrices (refits, the tyre search) go to LAPACK, which is faster there than the ~40 array
    operations of the closed form."""
    if len(m) <= _LAPACK_MAX_BATCH:
        # LAPACK refuses NaN/inf; those rows come back as no real eigenvector (the closed form's
        # NaNs, which callers mask).
        finite = np.isfinite(m).all(axis=(1, 2))
        vectors = np.full(m.shape, np.nan)
        real = np.zeros(m.shape[:2], dtype=bool)
        if finite.any():
            values, vecs = np.linalg.eig(m[finite])
            scale = (np.maximum(np.abs(values), 1e-12)
                     + np.abs(np.trace(m[finite], axis1=1, axis2=2))[:, None])
            vectors[finite] = vecs.real
            real[finite] = np.abs(values.imag) <= 1e-7 * scale
        return vectors, real
    tr = np.trace(m, axis1=1, axis2=2)
    c2 = (m[:, 0, 0] * m[:, 1, 1] - m[:, 0, 1] * m[:, 1, 0]
          + m[:, 0, 0] * m[:, 2, 2] - m[:, 0, 2] * m[:, 2, 0]
          + m[:, 1, 1] * m[:, 2, 2] - m[:, 1, 2] * m[:, 2, 1])
    det = np.linalg.det(m)
    a, b, c = -tr, c2, -det                          # lambda^3 + a lambda^2 + b lambda + c
    p = (b - a * a / 3.0).astype(complex)
    q = (2.0 * a ** 3 / 27.0 - a * b / 3.0 + c).astype(complex)
    disc = np.sqrt(q * q / 4.0 + p ** 3 / 27.0)
    u = (-q / 2.0 + disc) ** (1.0 / 3.0)
    u_alt = (-q / 2.0 - disc) ** (1.0 / 3.0)
    u = np.where(np.abs(u) >= np.abs(u_alt), u, u_alt)
    omega = np.exp(2j * np.pi / 3.0 * np.arange(3))
    uk = u[:, None] * omega[None]
    with np.errstate(invalid='ignore', divide='ignore'):
        roots = np.where(np.abs(uk) > 1e-300, uk - p[:, None] / (3.0 * uk), 0.0) - a[:, None] / 3.0
    scale = np.maximum(np.abs(roots), 1e-12) + np.abs(tr)[:, None]
    real = np.abs(roots.imag) <= 1e-7 * scale
    lam = roots.real
    shifted = m[:, None, :, :] - lam[:, :, None, None] * np.eye(3)[None, None]
    r0, r1, r2 = shifted[:, :, 0, :], shifted[:, :, 1, :], shifted[:, :, 2, :]
    crosses = np.stack([_cross(r0, r1), _cross(r0, r2), _cross(r1, r2)], axis=2)
    norms = np.sqrt((crosses * crosses).sum(axis=3))
    pick = np.argmax(norms, axis=2)
    vec = np.take_along_axis(crosses, pick[:, :, None, None], axis=2)[:, :, 0, :]
    vec = vec / np.maximum(np.sqrt((vec * vec).sum(axis=2, keepdims=True)), 1e-300)
    return np.transpose(vec, (0, 2, 1)), real


def _cross(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Cross products of 3-vectors along the last axis (np.cross, without its overhead)."""
    return np.stack([u[..., 1] * v[..., 2] - u[..., 2] * v[..., 1],
                     u[..., 2] * v[..., 0] - u[..., 0] * v[..., 2],
                     u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]], axis=-1)


def _fit(arcs: _Arcs, combos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    s = arcs.scatter[combos].sum(axis=1)     # -1 indexes the zero padding row
    return _fit_scatter(s)


def _arc_residual_ok(arcs: _Arcs, combos: np.ndarray, conic: np.ndarray,
                     params: EllipseFitParams) -> np.ndarray:
    """Each arc's approximate RMS Sampson distance (px) to the conic <= max_arc_residual."""
    s = arcs.scatter[combos]                  # (k, 4, 6, 6)
    g = arcs.grad_scatter[combos]
    c4 = conic[:, None, :, None]
    num = (np.matmul(s, c4)[..., 0] * conic[:, None, :]).sum(-1)
    den = (np.matmul(g, c4)[..., 0] * conic[:, None, :]).sum(-1)
    present = combos >= 0
    with np.errstate(invalid='ignore', divide='ignore'):
        rms = np.sqrt(np.abs(num) / den) * arcs.scale
    ok = np.where(present, rms <= params.max_arc_residual, True)
    return ok.all(axis=1) & np.all(np.where(present, den > 0, True), axis=1)


def _geometric(conic: np.ndarray, origin: tuple[float, float], scale: float
               ) -> tuple[np.ndarray, np.ndarray]:
    """(k, 6) conics in normalised coordinates -> (k, 5) cx, cy, a, b, angle in pixels."""
    a, b, c, d, e, f = conic.T
    det = 4 * a * c - b * b
    with np.errstate(invalid='ignore', divide='ignore'):
        x0 = (b * e - 2 * c * d) / det
        y0 = (b * d - 2 * a * e) / det
        fc = f + 0.5 * (d * x0 + e * y0)
        # The quadratic form [[qa, qb], [qb, qc]] of the centred ellipse; its eigenvalues in
        # closed form (a batched LAPACK eigh costs more than the whole rest here).
        qa, qb, qc = a / -fc, 0.5 * b / -fc, c / -fc
        half_sum, half_diff = 0.5 * (qa + qc), 0.5 * (qa - qc)
        radius = np.sqrt(half_diff * half_diff + qb * qb)
        small, large = half_sum - radius, half_sum + radius
    ok = (np.isfinite(small) & np.isfinite(large) & (det > 0) & (small > 0))
    small, large = np.where(ok, small, 1.0), np.where(ok, large, 1.0)
    semi_major = 1.0 / np.sqrt(small)
    semi_minor = 1.0 / np.sqrt(large)
    # The major axis, the small eigenvalue's eigenvector: a quarter turn from the large one's
    # angle, atan2(2 qb, qa - qc) / 2.
    angle = (0.5 * np.arctan2(2.0 * qb, 2.0 * half_diff) + 0.5 * np.pi) % np.pi
    geo = np.stack([x0 * scale + origin[0], y0 * scale + origin[1],
                    semi_major * scale, semi_minor * scale, angle], axis=1)
    return geo, ok & np.isfinite(geo).all(axis=1)


# ---------------------------------------------------------------------------------------------
# Validation

@lru_cache(maxsize=8)
def _circle_samples(n: int) -> tuple[np.ndarray, np.ndarray]:
    """(1, n) cosines and sines of n parameters evenly round the circle (read-only, shared)."""
    t = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    ct, st = np.cos(t)[None], np.sin(t)[None]
    ct.setflags(write=False)
    st.setflags(write=False)
    return ct, st


def _perimeter_samples(geo: np.ndarray, n: int) -> tuple[np.ndarray, ...]:
    cx, cy, a, b, ang = (geo[:, k:k + 1] for k in range(5))
    ct, st = _circle_samples(n)
    ca, sa = np.cos(ang), np.sin(ang)
    px = cx + a * ct * ca - b * st * sa
    py = cy + a * ct * sa + b * st * ca
    nx = b * ct * ca - a * st * sa            # outward normal R [b cos t, a sin t]
    ny = b * ct * sa + a * st * ca
    weight = np.sqrt((a * st) ** 2 + (b * ct) ** 2)      # ds/dt: arc-length weighting
    return px, py, nx, ny, weight


def _visible_fraction(geo: np.ndarray, shape: tuple[int, int], n_samples: int = 96
                      ) -> np.ndarray:
    """Fraction of each ellipse's perimeter (arc-length weighted) inside an image of `shape`."""
    h, w = shape
    px, py, _, _, weight = _perimeter_samples(geo, n_samples)
    xi, yi = np.rint(px), np.rint(py)
    inside = (xi >= 0) & (xi < w) & (yi >= 0) & (yi < h)
    return (weight * inside).sum(axis=1) / weight.sum(axis=1)


def _backed(px: np.ndarray, py: np.ndarray, normal_angle: np.ndarray, maps: np.ndarray
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """At points (px, py) with outward normals at normal_angle (rad, image frame): (inside the
    image, backed by an edge whose gradient follows the outward normal, ... the inward one),
    from support maps (H, W; bit k for direction bin k). Consistent gradient: one polarity all
    round (object darker or brighter than its surroundings), so the edge direction follows one
    of the two."""
    h, w = maps.shape
    xi = np.rint(px).astype(np.int64)
    yi = np.rint(py).astype(np.int64)
    visible = (xi >= 0) & (xi < w) & (yi >= 0) & (yi < h)
    normal_bin = (np.floor((normal_angle % (2 * np.pi)) * (_N_BINS / (2 * np.pi)))
                  .astype(np.int64) % _N_BINS)
    hit_out = np.zeros_like(visible)
    hit_in = np.zeros_like(visible)
    word, bv = maps[yi[visible], xi[visible]].astype(np.int64), normal_bin[visible]
    hit_out[visible] = (word >> bv) & 1
    hit_in[visible] = (word >> ((bv + _N_BINS // 2) % _N_BINS)) & 1
    return visible, hit_out, hit_in


def _support(geo: np.ndarray, e: _Edges, n_samples: int = 96, maps: np.ndarray | None = None
             ) -> tuple[np.ndarray, np.ndarray]:
    """(support over the visible perimeter, visible fraction of the perimeter) per ellipse;
    maps: other support maps than e's (edges within 1 px), e.g. a wider tolerance."""
    px, py, nx, ny, weight = _perimeter_samples(geo, n_samples)
    visible, hit_out, hit_in = _backed(px, py, np.arctan2(ny, nx),
                                       e.support_maps if maps is None else maps)
    total = weight.sum(axis=1)
    seen = (weight * visible).sum(axis=1)
    backed = np.maximum((weight * hit_out).sum(axis=1), (weight * hit_in).sum(axis=1))
    with np.errstate(invalid='ignore', divide='ignore'):
        support = np.where(seen > 0, backed / seen, 0.0)
    return support, seen / total


def _normal_coverage(geo: np.ndarray, e: _Edges, sectors: int = 16, per_sector: int = 4
                     ) -> np.ndarray:
    """Fraction of `sectors` equal ranges of the edge-normal direction (in the ellipse's frame)
    in which >= SECTOR_MIN_BACKED of the ellipse's points are backed by an edge (the polarity
    backing more overall). An ellipse's normal turns all the way round; straight poles, a bar
    or a kerb back only one or two directions, however well they line up with its sides.
    Points are spaced evenly in the normal's angle phi (t = atan2(b sin phi, a cos phi)), so the
    tips of a thin ellipse, where the normal turns fastest, get their share."""
    phi = (np.arange(sectors * per_sector) + 0.5) * (2 * np.pi / (sectors * per_sector))
    cx, cy, a, b, ang = (geo[:, k:k + 1] for k in range(5))
    t = np.arctan2(b * np.sin(phi)[None], a * np.cos(phi)[None])
    ca, sa = np.cos(ang), np.sin(ang)
    px = cx + a * np.cos(t) * ca - b * np.sin(t) * sa
    py = cy + a * np.cos(t) * sa + b * np.sin(t) * ca
    _, hit_out, hit_in = _backed(px, py, phi[None] + ang, e.support_maps)
    hit = np.where((hit_out.sum(axis=1) >= hit_in.sum(axis=1))[:, None], hit_out, hit_in)
    backed = hit.reshape(len(geo), sectors, per_sector).mean(axis=2)
    return (backed >= SECTOR_MIN_BACKED).mean(axis=1)


def _edge_pixels(e: _Edges) -> tuple[np.ndarray, np.ndarray]:
    """(P, 2) sub-pixel edge positions and (P, 2) their image gradients.

    Each Canny pixel moves along its gradient to the vertex of the parabola through the gradient
    magnitude at the pixel and its two neighbours across the edge (the usual sub-pixel Canny
    refinement); it matters for small and thin (edge-on) ellipses. Computed once per edge map."""
    if e.pixels is not None:
        return e.pixels
    ys, xs = np.nonzero(e.edges)
    gx, gy = e.dx[ys, xs].astype(float), e.dy[ys, xs].astype(float)
    grads = np.stack([gx, gy], axis=1)
    norm = np.hypot(gx, gy) + 1e-12
    sx = np.rint(gx / norm).astype(np.int64)
    sy = np.rint(gy / norm).astype(np.int64)
    h, w = e.edges.shape
    xa, ya = np.clip(xs + sx, 0, w - 1), np.clip(ys + sy, 0, h - 1)
    xb, yb = np.clip(xs - sx, 0, w - 1), np.clip(ys - sy, 0, h - 1)
    m0 = e.magnitude[ys, xs].astype(float)
    ma = e.magnitude[ya, xa].astype(float)
    mb = e.magnitude[yb, xb].astype(float)
    curvature = ma - 2.0 * m0 + mb
    with np.errstate(invalid='ignore', divide='ignore'):
        offset = np.where(curvature < 0, 0.5 * (mb - ma) / curvature, 0.0)
    offset = np.clip(np.nan_to_num(offset), -0.5, 0.5)
    pts = np.stack([xs + offset * sx, ys + offset * sy], axis=1)
    e.pixels = (pts, grads)
    return e.pixels


def _inlier_mask(geo: np.ndarray, pts: np.ndarray, grads: np.ndarray, tol: float
                 ) -> tuple[np.ndarray, np.ndarray]:
    """(K, P) edge pixels within tol px (Sampson) of each ellipse whose gradient agrees with its
    normal (|cos| >= 0.85), and (K, P) those distances."""
    cx, cy, a, b, ang = (geo[:, k:k + 1] for k in range(5))
    ca, sa = np.cos(ang), np.sin(ang)
    dxp, dyp = pts[None, :, 0] - cx, pts[None, :, 1] - cy
    uu = (ca * dxp + sa * dyp) / a
    vv = (-sa * dxp + ca * dyp) / b
    # Gradient of the implicit function in pixels, for the Sampson distance and the normal.
    gx = 2 * (uu * ca / a - vv * sa / b)
    gy = 2 * (uu * sa / a + vv * ca / b)
    norm = np.sqrt(gx * gx + gy * gy) + 1e-12          # (np.hypot is several times slower)
    dist = np.abs(uu * uu + vv * vv - 1.0) / norm
    gnorm = np.hypot(grads[:, 0], grads[:, 1])[None] + 1e-12
    cos = np.abs(grads[None, :, 0] * gx + grads[None, :, 1] * gy) / (gnorm * norm)
    return (dist <= tol) & (cos >= 0.85), dist


def _half_extents(geo: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Half width and half height of each ellipse's (cx, cy, a, b, angle) axis-aligned bounds."""
    c, s = np.cos(geo[:, 4]), np.sin(geo[:, 4])
    return np.hypot(geo[:, 2] * c, geo[:, 3] * s), np.hypot(geo[:, 2] * s, geo[:, 3] * c)


def _refine_batch(geo: np.ndarray, support: np.ndarray, e: _Edges, tol: float
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Refits each ellipse to all agreeing edge pixels near it; keeps a refit that is at least as
    well supported. Returns geometry, support, RMS residual (px) and visible fraction."""
    geo = geo.copy()
    support = support.copy()
    if not len(geo):
        return geo, support, np.zeros(0), np.zeros(0)
    pts, grads = _edge_pixels(e)
    # Only edge pixels near the ellipses' bounds are looked at (the crop's margin is wide). Those
    # farther than 3 tol are > 3 tol from every ellipse; the Sampson distance can still rate a
    # few of them within tol (beyond a thin ellipse's tips), so this drops only false inliers.
    hw, hh = _half_extents(geo)
    reach = 3.0 * tol
    near = ((pts[:, 0] >= (geo[:, 0] - hw).min() - reach)
            & (pts[:, 0] <= (geo[:, 0] + hw).max() + reach)
            & (pts[:, 1] >= (geo[:, 1] - hh).min() - reach)
            & (pts[:, 1] <= (geo[:, 1] + hh).max() + reach))
    pts, grads = pts[near], grads[near]
    h, w = e.edges.shape
    origin, scale = (w / 2.0, h / 2.0), max(w, h) / 2.0
    design = _design((pts[:, 0] - origin[0]) / scale, (pts[:, 1] - origin[1]) / scale)
    mask, dist = _inlier_mask(geo, pts, grads, tol)
    enough = mask.sum(axis=1) >= 6
    if enough.any():
        m = mask[enough].astype(float)
        scatter = np.matmul((m[:, :, None] * design[None]).transpose(0, 2, 1), design)
        conic, ok = _fit_scatter(scatter)
        new_geo, ok_geo = _geometric(conic, origin, scale)
        ok &= ok_geo & (new_geo[:, 3] > 0.5)
        new_support = np.zeros(len(new_geo))
        if ok.any():
            new_support[ok], _ = _support(new_geo[ok], e)
        better = ok & (new_support >= support[enough] - 0.02)
        idx = np.nonzero(enough)[0][better]
        if len(idx):
            geo[idx], support[idx] = new_geo[better], new_support[better]
            mask[idx], dist[idx] = _inlier_mask(geo[idx], pts, grads, tol)
    with np.errstate(invalid='ignore', divide='ignore'):
        residual = np.sqrt((mask * dist ** 2).sum(axis=1) / mask.sum(axis=1))
    return geo, support, residual, _visible_fraction(geo, e.edges.shape)


# ---------------------------------------------------------------------------------------------
# Candidate generation + validation shared by both modes

@dataclass
class _Scored:
    geo: np.ndarray        # (k, 5) pixels of the working image
    support: np.ndarray    # (k,) over the visible perimeter
    visible: np.ndarray    # (k,) visible fraction
    n_arcs: int
    n_candidates: int


def _candidates(e: _Edges, params: EllipseFitParams, box_mode: bool,
                min_semi_minor: float, diagonal_too: bool = False) -> _Scored:
    """Candidate ellipses from arc sets, with their support. With diagonal_too the arcs split
    in the 45-degree frame (see _arcs) give candidates too; both frames' arc sets are fitted
    in one batch (the scatter matrices share one normalisation)."""
    frames = [_arcs(e, params, diagonal=False)]
    if diagonal_too:
        frames.append(_arcs(e, params, diagonal=True))
    n_arcs = sum(len(arcs.quadrant) for arcs in frames)
    tol = 2.0
    parts, offset = [], 0
    for arcs in frames:
        if len(arcs.quadrant) >= 2:
            combos = (_box_combos(arcs, params, tol) if box_mode
                      else _full_combos(arcs, params, tol))
            parts.append(np.where(combos >= 0, combos + offset, -1))
        offset += len(arcs.quadrant)
    empty = _Scored(np.zeros((0, 5)), np.zeros(0), np.zeros(0), n_arcs, 0)
    combos = np.vstack(parts) if parts else np.zeros((0, 4), int)
    if not len(combos):
        return empty
    arcs = frames[0] if len(frames) == 1 else _joined(frames)
    conic, ok = _fit(arcs, combos)
    ok &= _arc_residual_ok(arcs, combos, conic, params)
    conic = conic[ok]
    n_candidates = len(combos)
    if not len(conic):
        return _Scored(np.zeros((0, 5)), np.zeros(0), np.zeros(0), n_arcs, n_candidates)
    geo, ok = _geometric(conic, arcs.origin, arcs.scale)
    h, w = e.edges.shape
    ok &= geo[:, 3] >= min_semi_minor
    ok &= geo[:, 3] >= params.min_axis_ratio * geo[:, 2]
    ok &= geo[:, 2] <= 2.0 * max(h, w)
    geo = geo[ok]
    support, visible = _support(geo, e, n_samples=64)
    return _Scored(geo, support, visible, n_arcs, n_candidates)


def _joined(frames: list[_Arcs]) -> _Arcs:
    """The arcs of several frames of one edge map as one set (indices run on frame by frame);
    only the fit-related fields are used afterwards, and they share origin and scale."""
    return _Arcs(np.concatenate([a.quadrant for a in frames]),
                 np.vstack([a.bbox for a in frames]),
                 np.concatenate([a.length for a in frames]),
                 np.vstack([a.mean for a in frames]),
                 np.vstack([a.scatter[:-1] for a in frames] + [np.zeros((1, 6, 6))]),
                 np.vstack([a.grad_scatter[:-1] for a in frames] + [np.zeros((1, 6, 6))]),
                 frames[0].origin, frames[0].scale)


def _outer_tyre_search(row: np.ndarray, e: _Edges, n_rays: int = 72
                       ) -> tuple[np.ndarray, float, float] | None:
    """The tyre's outer contour when the chosen ellipse is the rim (tyre vs rim, step 8).

    A rim ellipse is brighter inside than just outside it (the dark tyre band). Then, along each
    of its outward normals, the outer edge is the strongest rise of intensity 1.5 px to 0.4 a px
    out (dark rubber -> background), found on the smoothed image, where Canny often misses it
    (dark tyre on dark road). The ray hits are fitted (direct least squares, one trimming pass);
    the fit counts if it is concentric with the rim, 3-45 % larger (semi-minor grown as much as
    the semi-major, _tyre_minor, within 10 %), with >= OUTER_MIN_RAYS of the
    rays within 1.5 px of it (where the road behind is darker than the tyre there is no rise).
    Returns (geometry, support = that ray fraction x visible, RMS residual).
    """
    cx, cy, a, b, ang = (float(v) for v in row)
    h, w = e.smooth.shape
    t = np.linspace(0.0, 2 * np.pi, n_rays, endpoint=False)
    ca, sa = math.cos(ang), math.sin(ang)
    px = cx + a * np.cos(t) * ca - b * np.sin(t) * sa
    py = cy + a * np.cos(t) * sa + b * np.sin(t) * ca
    nx = b * np.cos(t) * ca - a * np.sin(t) * sa
    ny = b * np.cos(t) * sa + a * np.sin(t) * ca
    norm = np.hypot(nx, ny)
    nx, ny = nx / norm, ny / norm
    step = 0.5
    offsets = np.arange(-1.5, 0.4 * a + step, step)
    sx = (px[:, None] + offsets[None] * nx[:, None]).astype(np.float32)
    sy = (py[:, None] + offsets[None] * ny[:, None]).astype(np.float32)
    inside = (sx >= 0) & (sx <= w - 1) & (sy >= 0) & (sy <= h - 1)
    profile = cv2.remap(e.smooth.astype(np.float32), sx, sy, cv2.INTER_LINEAR,
                        borderMode=cv2.BORDER_REPLICATE)
    slope = np.diff(profile, axis=1) / step           # intensity change per px outward
    mid = offsets[:-1] + step / 2
    visible_rays = inside.all(axis=1)
    if visible_rays.mean() < 0.5:
        return None
    at_rim = slope[:, np.abs(mid) <= 1.0].mean(axis=1)
    # Only a rim (bright inside, dark tyre outside) starts the search.
    if np.median(at_rim[visible_rays]) >= -2.0:
        return None
    search = mid >= 1.5
    rise = np.where(search[None], slope, -np.inf)
    k = np.argmax(rise, axis=1)
    peak = rise[np.arange(n_rays), k]
    strong = visible_rays & (peak >= np.maximum(OUTER_MIN_RISE, 0.25 * np.abs(at_rim)))
    if strong.mean() < OUTER_MIN_RAYS:
        return None
    dist = mid[k]
    qx, qy = px + dist * nx, py + dist * ny
    pts = np.stack([qx[strong], qy[strong]], axis=1)
    geo = None
    for _ in range(2):
        if len(pts) < 8:
            return None
        origin = (float(pts[:, 0].mean()), float(pts[:, 1].mean()))
        spread = float(max(np.ptp(pts[:, 0]), np.ptp(pts[:, 1]), 1.0)) / 2.0
        d = _design((pts[:, 0] - origin[0]) / spread, (pts[:, 1] - origin[1]) / spread)
        conic, ok = _fit_scatter((d.T @ d)[None])
        if not ok[0]:
            return None
        fitted, ok = _geometric(conic, origin, spread)
        if not ok[0]:
            return None
        geo = fitted[0]
        residual = _point_distances(geo, pts)
        pts = pts[residual <= max(1.5, 2.0 * float(np.median(residual)))]
    all_pts = np.stack([qx, qy], axis=1)
    hits = strong & (_point_distances(geo, all_pts) <= 1.5)
    ocx, ocy, oa, ob, oang = geo
    d_angle = abs((oang - ang + math.pi / 2) % math.pi - math.pi / 2)
    if (math.hypot(ocx - cx, ocy - cy) > 0.1 * b + 1.0 or not 1.03 * a <= oa <= 1.45 * a
            or abs(ob - _tyre_minor(a, b, oa)) > 0.1 * oa or (d_angle > 0.15 and b / a < 0.9)
            or hits.mean() < OUTER_MIN_RAYS):
        return None
    rms = float(np.sqrt(np.mean(_point_distances(geo, all_pts[hits]) ** 2)))
    return geo, float(hits.mean()), rms


def _with_box_family(scored: _Scored, e: _Edges, box: np.ndarray, min_minor: float,
                     params: EllipseFitParams) -> _Scored:
    """The arc-based candidates plus those of the box family (see _box_family) that the edges
    back: the BOX_FAMILY_KEEP members best backed within BOX_FAMILY_TOLS[0] px, refined onto
    the agreeing edge pixels with each tolerance of BOX_FAMILY_TOLS in turn (from the box to a
    faint or broken tyre that gave no usable arcs), kept when the backing goes round them
    (_normal_coverage >= BOX_FAMILY_MIN_COVERAGE: no arcs vouch for their curvature, and two
    straight poles in a thin box back an inscribed ellipse's sides, never its ends). From then
    on they are scored, refined, accepted or refused like the arc-based ones; their bounds are
    near the box's (IoU >= BOX_MATCH_IOU), so they usually get the lower support bar of
    BOX_MATCH_SUPPORT_FACTOR."""
    family = _box_family(box, min_minor, params.min_axis_ratio)
    if not len(family):
        return scored
    # e's maps (edges within 1 px) dilated on to the first tolerance.
    wide = _dilate_bits(e.support_maps, int(round(BOX_FAMILY_TOLS[0])) - 1)
    loose, _ = _support(family, e, n_samples=64, maps=wide)
    family = family[np.argsort(-loose, kind='stable')[:BOX_FAMILY_KEEP]]
    support, visible = _support(family, e, n_samples=64)
    for tol in BOX_FAMILY_TOLS:
        family, support, _, visible = _refine_batch(family, support, e, tol=tol)
    keep = _normal_coverage(family, e) >= BOX_FAMILY_MIN_COVERAGE
    return _Scored(np.vstack([scored.geo, family[keep]]), np.r_[scored.support, support[keep]],
                   np.r_[scored.visible, visible[keep]], scored.n_arcs,
                   scored.n_candidates + len(family))


def _fits_box(geo: np.ndarray, visible: np.ndarray, box: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray]:
    """(box IoU of each ellipse's bounds, whether the ellipse may be the box's wheel as far as
    visibility and box fit go: >= half its perimeter in the crop, IoU >= 0.3, no overshoot)."""
    iou = _bbox_iou(geo, box)
    return iou, (visible >= 0.5) & (iou >= 0.3) & (_box_overshoot(geo, box) <= MAX_BOX_OVERSHOOT)


def _box_family(box: np.ndarray, min_minor: float, min_axis_ratio: float) -> np.ndarray:
    """Ellipses whose bounds are the box (or the box shrunk about its centre by the factors in
    BOX_FAMILY_SCALES, for loose boxes): for bounds half-width W and half-height H, an ellipse
    at angle th has a^2 + b^2 = W^2 + H^2 and a^2 - b^2 = (W^2 - H^2) / cos 2 th; one per angle
    of BOX_FAMILY_ANGLES over [0, pi / 2) (th + pi / 2 gives the same ellipse again), and in a
    thin box also at BOX_FAMILY_TILTS of the largest tilt from its long axis (|cos 2 th| = |W^2
    - H^2| / (W^2 + H^2), where b reaches 0), to either side. Candidates only: each is scored
    and refined on the edges like the arc-based ones."""
    cx, cy = 0.5 * (box[0] + box[2]), 0.5 * (box[1] + box[3])
    grid = np.linspace(0.0, np.pi / 2, BOX_FAMILY_ANGLES, endpoint=False)
    rows = []
    for s in BOX_FAMILY_SCALES:
        w, h = 0.5 * s * (box[2] - box[0]), 0.5 * s * (box[3] - box[1])
        total = w * w + h * h
        th = grid
        if min(w, h) <= BOX_FAMILY_TILT_MAX_RATIO * max(w, h) and total > 0:
            largest_tilt = 0.5 * math.acos(abs(h * h - w * w) / total)
            tilts = largest_tilt * np.asarray(BOX_FAMILY_TILTS)
            th = np.r_[grid, (np.pi / 2 if h > w else 0.0) + np.r_[tilts, -tilts]] % (np.pi / 2)
        c2 = np.cos(2 * th)
        # At 45 degrees (c2 = 0) only a square box has such ellipses (circles, which th = 0
        # gives already): skipped.
        with np.errstate(divide='ignore', invalid='ignore'):
            diff = (w * w - h * h) / c2
        ok = np.isfinite(diff) & (np.abs(diff) < total) & (np.abs(c2) > 1e-3)
        a2, b2 = 0.5 * (total + diff[ok]), 0.5 * (total - diff[ok])
        # a2 < b2 means the axis at th is the minor one: the major axis is turned by pi/2.
        angle = np.where(a2 >= b2, th[ok], th[ok] + np.pi / 2) % np.pi
        major, minor = np.sqrt(np.maximum(a2, b2)), np.sqrt(np.minimum(a2, b2))
        rows.append(np.stack([np.full(len(angle), cx), np.full(len(angle), cy), major, minor,
                              angle], axis=1))
    geo = np.vstack(rows)
    keep = (geo[:, 3] >= min_minor) & (geo[:, 3] >= min_axis_ratio * geo[:, 2])
    return geo[keep]


def _stretch_to_box(row: np.ndarray, box: np.ndarray) -> tuple[np.ndarray, float] | None:
    """An upright edge-on pick (axis ratio < EDGE_ON_MAX_RATIO, major axis within
    EDGE_ON_MAX_LEAN of vertical) spanning less than EDGE_ON_MIN_SPAN of the box's height is a
    part of the tyre (the rider's leg, the frame or a shadow hides the rest, and a thin
    ellipse's arcs rarely reach both tips): its width, lean and centre line are kept and it is
    lengthened along its major axis to the box's top and bottom (the box is tight around the
    tyre). Returns (geometry, the spanned fraction, to scale the support by) or None."""
    cx, cy, a, b, ang = (float(v) for v in row)
    ca, sa = math.cos(ang), math.sin(ang)
    if b >= EDGE_ON_MAX_RATIO * a or abs(sa) < math.cos(EDGE_ON_MAX_LEAN):
        return None
    half_height = math.hypot(a * sa, b * ca)
    half_width = math.hypot(a * ca, b * sa)
    box_half = 0.5 * (box[3] - box[1])
    span = half_height / box_half
    if span >= EDGE_ON_MIN_SPAN or not (box[0] - half_width <= cx <= box[2] + half_width):
        return None
    # Slide the centre along the major axis to the box's mid height; grow a until the vertical
    # half-extent sqrt(a^2 sin^2 + b^2 cos^2) is the box's half height.
    shift = (0.5 * (box[1] + box[3]) - cy) / sa
    new_a = math.sqrt(max(box_half ** 2 - (b * ca) ** 2, 0.0)) / abs(sa)
    if new_a <= a:
        return None
    return np.array([cx + shift * ca, cy + shift * sa, new_a, b, ang]), span


def _foot_points(x: np.ndarray, y: np.ndarray, a: float, b: float
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Nearest points (qx, qy) on the centred, axis-aligned ellipse (a, b) to points (x, y) and
    the unit outward normals there. In the first quadrant (signs restored after): the nearest
    of FOOT_GRID parameter samples, then FOOT_NEWTON_STEPS Newton steps on the foot point's
    condition. The grid keeps a point inside a thin ellipse on its near side, where Newton
    alone can slide to the tip; it is fine enough that three steps converge (from 9 samples
    five did not near a thin ellipse's tips: distances up to 0.8 px long). The parameter is
    carried as its cosine and sine, each step d applied as the rotation by atan(d): the same
    root, without a sine and cosine per step."""
    ax_, ay_ = np.abs(x), np.abs(y)
    # Squared distance to each sample, less ax^2 + ay^2 (the same for all samples of a point).
    d2 = (np.stack((ax_, ay_), axis=1) @ np.stack((-2.0 * a * _FOOT_COS, -2.0 * b * _FOOT_SIN))
          + (a * a * _FOOT_COS ** 2 + b * b * _FOOT_SIN ** 2))
    nearest = np.argmin(d2, axis=1)
    c, s = _FOOT_COS[nearest], _FOOT_SIN[nearest]
    k = a * a - b * b
    aax, bay = a * ax_, b * ay_
    for _ in range(FOOT_NEWTON_STEPS):
        f = s * (k * c - aax) + bay * c
        fp = k * (c * c - s * s) - aax * c - bay * s
        d = f / np.where(np.abs(fp) < 1e-9, -1e-9, fp)
        root = np.sqrt(1.0 + d * d)
        c, s = (c + d * s) / root, (s - d * c) / root
        if len(c) and (c.min() < 0.0 or s.min() < 0.0):  # past an axis: the point on it
            c, s = np.where(s < 0.0, 1.0, np.maximum(c, 0.0)), np.where(c < 0.0, 1.0,
                                                                       np.maximum(s, 0.0))
    nx, ny = np.copysign(b * c, x), np.copysign(a * s, y)
    norm = np.sqrt(nx * nx + ny * ny) + 1e-12
    return np.copysign(a * c, x), np.copysign(b * s, y), nx / norm, ny / norm


@dataclass
class _OutlineTerms:
    """Residuals of edge pixels against a tyre outline; Jacobian rows on request (the fit uses
    those of the pixels it keeps, a few of all near the band)."""

    side: np.ndarray      # signed distance to the outline, outward + (px)
    alignment: np.ndarray    # unit gradient . the outline's outward normal there
    side_agrees: np.ndarray  # alignment, signed by the polarity, >= OUTLINE_MIN_ALIGNMENT
    tip: np.ndarray       # along-axis distance beyond the outline's end, |u| - (a_c + cap) (px)
    at_tip: np.ndarray    # near an end, across the band, gradient along the axis
    p: np.ndarray         # the outline (cx, cy, a_c, b_c, angle, t)
    u: np.ndarray         # pixel positions in the outline's frame
    v: np.ndarray
    foot: tuple[np.ndarray, ...]  # (qx, qy, nlx, nly): foot points and normals, outline frame
    cap: np.ndarray       # the round end's reach beyond a_c at each pixel's v

    def side_jacobian(self, rows: np.ndarray) -> np.ndarray:
        """(len(rows), 6) derivatives of `side` by p."""
        ac, bc, th = self.p[2], self.p[3], self.p[4]
        c, s = math.cos(th), math.sin(th)
        qx, qy, nlx, nly = (q[rows] for q in self.foot)
        return np.stack([-(c * nlx - s * nly), -(s * nlx + c * nly), -nlx * qx / ac,
                         -nly * qy / bc, nlx * qy - nly * qx, np.full(len(qx), -1.0)], axis=1)

    def tip_jacobian(self, rows: np.ndarray) -> np.ndarray:
        """(len(rows), 6) derivatives of `tip` by p."""
        th, t = self.p[4], self.p[5]
        c, s = math.cos(th), math.sin(th)
        u, v, cap = self.u[rows], self.v[rows], self.cap[rows]
        su = np.where(u < 0, -1.0, 1.0)
        return np.stack([-su * c + v * s / cap, -su * s - v * c / cap, np.full(len(u), -1.0),
                         np.zeros(len(u)), su * v - u * v / cap, -t / cap], axis=1)


def _outline_terms(p: np.ndarray, pts: np.ndarray, unit: np.ndarray, polarity: float
                   ) -> _OutlineTerms:
    """For a tyre outline p = (cx, cy, a_c, b_c, angle, t), the boundary of the tube-centre
    ellipse (a_c, b_c) grown by t: each edge pixel's signed distance to it, and for pixels at
    its ends (gradient along the axis) the along-axis distance to its tip."""
    cx, cy, ac, bc, th, t = p
    c, s = math.cos(th), math.sin(th)
    dx, dy = pts[:, 0] - cx, pts[:, 1] - cy
    u, v = c * dx + s * dy, -s * dx + c * dy
    foot = _foot_points(u, v, ac, bc)
    qx, qy, nlx, nly = foot
    side = nlx * (u - qx) + nly * (v - qy) - t
    alignment = unit[:, 0] * (c * nlx - s * nly) + unit[:, 1] * (s * nlx + c * nly)
    agrees = polarity * alignment >= OUTLINE_MIN_ALIGNMENT
    along = polarity * np.where(u < 0, -1.0, 1.0) * (unit[:, 0] * c + unit[:, 1] * s)
    at_tip = ((np.abs(u) >= (1.0 - OUTLINE_TIP_REACH) * ac) & (np.abs(v) <= bc + t + OUTLINE_TOL)
              & (along >= OUTLINE_MIN_ALIGNMENT))
    # An end is the round cap of radius t about the tube-centre ellipse's tip: a pixel off the
    # axis by v meets it sqrt(t^2 - v^2) beyond a_c, not t (which pulled the ends in).
    cap = np.sqrt(np.maximum(t * t - np.minimum(v * v, 0.9 * t * t), 1e-12))
    tip = np.abs(u) - (ac + cap)
    return _OutlineTerms(side, alignment, agrees, tip, at_tip, p, u, v, foot, cap)


def _outline_backing(p: np.ndarray, pts: np.ndarray, unit: np.ndarray, polarity: float) -> int:
    """Edge pixels within OUTLINE_TOL of an outline with agreeing gradient (sides and tips)."""
    terms = _outline_terms(p, pts, unit, polarity)
    return int(np.sum((terms.at_tip & (np.abs(terms.tip) <= OUTLINE_TOL))
                      | (~terms.at_tip & terms.side_agrees & (np.abs(terms.side) <= OUTLINE_TOL))))


def _fit_tyre_outline(row: np.ndarray, e: _Edges) -> np.ndarray:
    """A thin pick (axis ratio < OUTLINE_MAX_RATIO) refitted as a tyre's outline.

    A tyre is a torus: seen near edge-on its outline is the tube-centre ellipse grown by the
    tube's radius t (a band with round ends; straight sides when exactly edge-on, bulging a
    little when the bicycle leans), not an ellipse, and the least-squares ellipse through it
    comes out too long. Its ellipse (what geometry and labels mean, the outline's extents) is
    (a_c + t, b_c + t). Fitted by damped Gauss-Newton with Huber weights to the edge pixels
    whose gradient agrees with the outline's normal (their distance to the outline) and to the
    band's ends (pixels up to OUTLINE_TIP_REACH a_c inside the tips with the gradient along the
    axis: their along-axis distance to the tip), from t = b / 2. Kept only when more edge pixels
    back it than back the pick (a side view's ring stays as it is, and so does a pick on
    noise); otherwise, or if it does not converge to a sane outline, the pick is returned."""
    cx, cy, a, b, ang = (float(v) for v in row)
    if not b < OUTLINE_MAX_RATIO * a:
        return row
    pts, grads = _edge_pixels(e)
    hw, hh = _half_extents(row[None])
    near = (np.abs(pts[:, 0] - cx) <= hw[0] + 3.0) & (np.abs(pts[:, 1] - cy) <= hh[0] + 3.0)
    pts, grads = pts[near].astype(float), grads[near].astype(float)
    if len(pts) < OUTLINE_MIN_PIXELS:
        return row
    unit = grads / (np.hypot(grads[:, 0], grads[:, 1])[:, None] + 1e-12)
    tol = OUTLINE_TOL
    pick = np.array([cx, cy, a, max(b, 0.3), ang, 0.0])
    # The outline's polarity (dark tyre on a lighter road or the reverse), from the pick: the
    # sign of gradient along its normal that more of the edge pixels on it agree with.
    at_pick = _outline_terms(pick, pts, unit, 1.0)
    on_pick = np.abs(at_pick.side) <= tol
    backed_by = [int(np.sum(on_pick & (sign * at_pick.alignment >= OUTLINE_MIN_ALIGNMENT)))
                 for sign in (1.0, -1.0)]
    polarity = 1.0 if backed_by[0] >= backed_by[1] else -1.0
    p = np.array([cx, cy, a - 0.5 * b, 0.5 * b, ang, 0.5 * b])
    for it in range(OUTLINE_ITERATIONS):
        terms = _outline_terms(p, pts, unit, polarity)
        side = ~terms.at_tip & terms.side_agrees & (np.abs(terms.side)
                                                    <= tol + (2.0 if it < 2 else 0.0))
        reach = OUTLINE_TIP_REACH * p[2] if it < OUTLINE_ITERATIONS - 2 else tol
        tip = terms.at_tip & (terms.tip >= -reach) & (terms.tip <= tol)
        if side.sum() + tip.sum() < OUTLINE_MIN_PIXELS:
            return row
        jac = np.concatenate([terms.side_jacobian(side), terms.tip_jacobian(tip)])
        res = np.concatenate([terms.side[side], terms.tip[tip]])
        weight = np.minimum(1.0, tol / np.maximum(np.abs(res), 1e-9))
        normal_eq = jac.T @ (weight[:, None] * jac)
        normal_eq += 1e-3 * np.diag(np.diag(normal_eq) + 1e-6)
        try:
            p = p + np.linalg.solve(normal_eq, -(jac.T @ (weight * res)))
        except np.linalg.LinAlgError:
            return row
        if not np.all(np.isfinite(p)):
            return row
        p[3], p[5] = max(p[3], 0.3), max(p[5], 0.3)
        p[2] = max(p[2], p[3])
    new_a, new_b = p[2] + p[5], p[3] + p[5]
    if not (new_a > new_b > 0.5) or abs(new_a - a) > 0.35 * a or new_b > 2.5 * b + 2.0:
        return row
    backing = _outline_backing(p, pts, unit, polarity)
    if backing < OUTLINE_MIN_PIXELS or backing <= _outline_backing(pick, pts, unit, polarity):
        return row
    return np.array([p[0], p[1], new_a, new_b, p[4]])


def _outlines_within_box(geo: np.ndarray, support: np.ndarray, visible: np.ndarray,
                         e: _Edges, box: np.ndarray, min_support: float
                         ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(geo, support, visible) with the thin, backed candidates that overshoot the box
    refitted as tyre outlines (_fit_tyre_outline; the best OUTLINE_MAX_REFITS by support) and
    scored again: an edge-on tyre's least-squares ellipse is too long by enough to be refused by
    a box drawn tight around the tyre. The refit starts shortened to the box (a thin ellipse's
    bounds scale with its semi-major), or where that one is refused, from the candidate."""
    overshoot = _box_overshoot(geo, box)
    over = ((geo[:, 3] < OUTLINE_MAX_RATIO * geo[:, 2]) & (visible >= 0.5)
            & (support >= 0.8 * min_support) & (overshoot > MAX_BOX_OVERSHOOT))
    if not over.any():
        return geo, support, visible
    geo, support, visible = geo.copy(), support.copy(), visible.copy()
    refitted = []
    for k in np.flatnonzero(over)[np.argsort(-support[over])][:OUTLINE_MAX_REFITS]:
        candidate = geo[k].copy()
        start = candidate.copy()
        start[2] = max(start[2] / overshoot[k], start[3] / OUTLINE_MAX_RATIO)
        refit = _fit_tyre_outline(start, e)
        if refit is start:  # refused (it returns the very row it was given)
            refit = _fit_tyre_outline(candidate, e)
        if refit is not candidate:
            geo[k] = refit
            refitted.append(k)
    if refitted:
        support[refitted], visible[refitted] = _support(geo[refitted], e)
    return geo, support, visible


def _tyre_minor(a_in, b_in, a_out):
    """Semi-minor of a tyre outline of semi-major a_out around a rim (or inner tyre contour)
    ellipse (a_in, b_in): the tyre's cross-section is round, so its outline is the inner one
    grown by the same amount along both axes (as the renderer's tori; a scaled copy would be as
    thin as the rim, which an edge-on tyre's band is not)."""
    return b_in + (a_out - a_in)


def _fills_box(row: np.ndarray, box: np.ndarray) -> float:
    """How much of the box an ellipse spans: the larger of (bounds width / box width) and (bounds
    height / box height); 0 when its centre is off the box centre by > 15 % of the box size."""
    cx, cy, a, b, ang = (float(v) for v in row)
    c, s = math.cos(ang), math.sin(ang)
    hw, hh = math.hypot(a * c, b * s), math.hypot(a * s, b * c)
    bw, bh = box[2] - box[0], box[3] - box[1]
    if (abs(cx - 0.5 * (box[0] + box[2])) > 0.15 * bw
            or abs(cy - 0.5 * (box[1] + box[3])) > 0.15 * bh):
        return 0.0
    return max(2 * hw / bw, 2 * hh / bh)


def _grow_to_tyre(row: np.ndarray, e: _Edges, box: np.ndarray
                  ) -> tuple[np.ndarray, float] | None:
    """The tyre's outer contour from a rim ellipse that fills clearly less of the wheel box than
    a tyre would (fill < RIM_MAX_BOX_FILL), or less than RIM_MAX_BOX_FILL_EDGE while brighter
    inside than outside (a rim in a dark tyre).

    Concentric outlines with the semi-major scaled by s in RIM_TO_TYRE_SCALES and the
    semi-minor grown by as much (_tyre_minor; staying within the box + 8 %) are scored by the
    median intensity step across their perimeter on the smoothed image, of the
    polarity opposite to the pick's own edge (bright rim -> dark tyre -> lighter road); the best
    with a median step >= GROW_MIN_STEP is the tyre. Without one, and only below
    RIM_MAX_BOX_FILL, the typical rim / tyre radius ratio (RIM_TO_TYRE_RATIO) gives the scale.
    Returns (geometry, support factor): the fraction of the perimeter with at least half the
    median step, or RIM_INFERRED_SUPPORT when inferred from the ratio alone (a weaker ellipse)."""
    cx, cy, a, b, ang = (float(v) for v in row)
    fill = _fills_box(row, box)
    if fill <= 0.0:
        return None
    low, high = RIM_TO_TYRE_SCALES
    scales = np.arange(low, high + 1e-9, 0.02)
    # Grown outlines (semi-major scaled by s) that stay within the box + 8 %.
    grown_a = a * scales
    grown_b = _tyre_minor(a, b, grown_a)
    within = np.array([_fills_box(np.array([cx, cy, ga, gb, ang]), box) <= 1.08
                       for ga, gb in zip(grown_a, grown_b)])
    if not within.any():
        return None
    scales = scales[within]
    # Row 0 is the pick itself, then the grown outlines.
    ga, gb = np.r_[a, grown_a[within]][:, None], np.r_[b, grown_b[within]][:, None]
    t = np.linspace(0.0, 2 * np.pi, 64, endpoint=False)
    ca, sa = math.cos(ang), math.sin(ang)
    cos_t, sin_t = np.cos(t)[None], np.sin(t)[None]
    px = cx + cos_t * ca * ga - sin_t * sa * gb
    py = cy + cos_t * sa * ga + sin_t * ca * gb
    nx, ny = cos_t * ca * gb - sin_t * sa * ga, cos_t * sa * gb + sin_t * ca * ga
    norm = np.hypot(nx, ny)
    nx, ny = nx / norm, ny / norm
    h, w = e.smooth.shape
    smooth = e.smooth.astype(np.float32)
    outside = cv2.remap(smooth, (px + nx).astype(np.float32), (py + ny).astype(np.float32),
                        cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    inside = cv2.remap(smooth, (px - nx).astype(np.float32), (py - ny).astype(np.float32),
                       cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    step = 0.5 * (outside - inside)                  # gray levels per px, outward
    seen = (px >= 0) & (px <= w - 1) & (py >= 0) & (py <= h - 1)
    if seen.mean() < 0.5:
        return None
    step = np.where(seen, step, np.nan)
    at_pick = float(np.nanmedian(step[0]))
    # The tyre's outer edge has the opposite polarity of the rim's edge (bright rim -> dark
    # tyre -> lighter road); the rim's own steps (the pick's polarity) must not be taken.
    looks_like_rim = at_pick <= -OUTER_MIN_RISE          # bright inside, dark tyre outside
    if fill >= RIM_MAX_BOX_FILL and not looks_like_rim:
        return None
    polarity = 1.0 if at_pick <= 0.0 else -1.0
    signed = polarity * step[1:]
    # Median over the perimeter: robust to the rider's leg or the frame crossing the tyre.
    strength = np.nanmedian(signed, axis=1)
    k = int(np.argmax(strength))
    if strength[k] >= GROW_MIN_STEP:
        scale = float(scales[k])
        factor = float(np.nanmean(signed[k] >= 0.5 * strength[k]))
    elif fill < RIM_MAX_BOX_FILL:
        scale = float(np.clip(1.0 / RIM_TO_TYRE_RATIO, low, scales[-1]))
        factor = RIM_INFERRED_SUPPORT
    else:
        return None
    return np.array([cx, cy, a * scale, _tyre_minor(a, b, a * scale), ang]), factor


def _point_distances(geo_row: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Sampson distances (px) of points to an ellipse."""
    cx, cy, a, b, ang = geo_row
    ca, sa = math.cos(ang), math.sin(ang)
    dxp, dyp = pts[:, 0] - cx, pts[:, 1] - cy
    uu = (ca * dxp + sa * dyp) / a
    vv = (-sa * dxp + ca * dyp) / b
    gx = 2 * (uu * ca / a - vv * sa / b)
    gy = 2 * (uu * sa / a + vv * ca / b)
    return np.abs(uu * uu + vv * vv - 1.0) / (np.hypot(gx, gy) + 1e-12)


def _to_ellipse(row: np.ndarray, sx: float = 1.0, sy: float = 1.0,
                offset: tuple[float, float] = (0.0, 0.0)) -> Ellipse:
    """A working-image ellipse in the image's pixels (the crop at offset, resized by sx, sy)."""
    cx, cy, a, b, ang = (float(v) for v in row)
    # The inverse of the crop's resize: pixel centres, not pixel indices, scale.
    x, y = rescale_pixel_coords([cx, cy], 1.0 / sx, 1.0 / sy, -offset[0] * sx, -offset[1] * sy)
    scale = 0.5 * (sx + sy)
    return Ellipse(float(x), float(y), a / scale, b / scale, ang)


def _distinct_best(geo: np.ndarray, score: np.ndarray, count: int) -> np.ndarray:
    """Indices of the `count` best-scored ellipses, one per cell of a coarse (center, axes,
    angle) grid, so that near-copies of one ellipse (many arc sets give it) do not crowd out
    the others (the tyre's outer contour behind many copies of the rim)."""
    order = np.argsort(-score, kind='stable')
    size = np.maximum(geo[order, 3], 2.0)
    cells = np.stack([np.floor(geo[order, 0] / (0.15 * size)),
                      np.floor(geo[order, 1] / (0.15 * size)),
                      np.floor(np.log(geo[order, 2]) / 0.06),
                      np.floor(np.log(geo[order, 3]) / 0.06),
                      np.floor(geo[order, 4] / 0.15)], axis=1)
    # One int64 key per cell (each coordinate offset into 12 bits) for a fast 1-D unique.
    cells = cells.astype(np.int64) - cells.min(axis=0).astype(np.int64)
    key = np.zeros(len(cells), np.int64)
    for column in range(cells.shape[1]):
        key = (key << 12) + np.minimum(cells[:, column], 4095)
    _, first = np.unique(key, return_index=True)
    return order[np.sort(first)[:count]]


def _cluster(geo: np.ndarray, score: np.ndarray) -> np.ndarray:
    """Indices of the best-scored ellipse of each group of near-duplicates (greedy)."""
    order = np.argsort(-score, kind='stable').tolist()
    rows = geo.tolist()  # Python floats: a loop over numpy scalars was several times slower
    kept: list[int] = []
    for k in order:
        cx, cy, a, b, ang = rows[k]
        duplicate = False
        for j in kept:
            cj = rows[j]
            size = max(b, cj[3])
            if math.hypot(cx - cj[0], cy - cj[1]) > 0.2 * size:
                continue
            if abs(a - cj[2]) > 0.15 * max(a, cj[2]) or abs(b - cj[3]) > 0.15 * max(b, cj[3]):
                continue
            # Orientation only matters for clearly elongated ellipses.
            d_ang = abs((ang - cj[4] + math.pi / 2) % math.pi - math.pi / 2)
            if min(b / a, cj[3] / cj[2]) < 0.85 and d_ang > 0.2:
                continue
            duplicate = True
            break
        if not duplicate:
            kept.append(k)
    return np.array(kept, dtype=int)


# ---------------------------------------------------------------------------------------------
# Public API

def detect_ellipses(image: np.ndarray, params: EllipseFitParams | None = None,
                    encoding: str | None = None, min_semi_minor: float = 4.0
                    ) -> list[WheelEllipse]:
    """All ellipses in a whole image, best supported first (full-image mode)."""
    params = params or EllipseFitParams.full_image()
    gray = to_gray(image, encoding)
    if gray.shape[0] < 8 or gray.shape[1] < 8:
        return []
    e = _edges(gray, params)
    scored = _candidates(e, params, box_mode=False, min_semi_minor=min_semi_minor)
    good = (scored.support >= params.min_support) & (scored.visible >= 0.5)
    geo, support = scored.geo[good], scored.support[good]
    # Pre-cluster so that refinement runs once per distinct ellipse.
    first = _cluster(geo, support)
    geo, support = geo[first], support[first]
    geo, support, residual, visible = _refine_batch(geo, support, e, tol=1.5)
    full_support = support * visible
    good = ((support >= params.min_support) & (geo[:, 3] >= params.min_axis_ratio * geo[:, 2])
            & (residual <= params.max_residual))
    keep = _cluster(geo[good], full_support[good])
    idx = np.nonzero(good)[0][keep]
    return [WheelEllipse(_to_ellipse(geo[k]), float(full_support[k]),
                         float(residual[k])) for k in idx]


def _box_tuple(box) -> tuple[float, float, float, float]:
    if isinstance(box, WheelDetection):
        values = (box.x_min, box.y_min, box.x_max, box.y_max)
    else:
        values = tuple(box)
        if len(values) != 4:
            raise ValueError(f'box must be (x_min, y_min, x_max, y_max), got {box!r}')
    values = tuple(float(v) for v in values)
    if not all(math.isfinite(v) for v in values):
        raise ValueError(f'box {values} has non-finite coordinates')
    return values


def _work_scale(box_width: float, box_height: float, work_size: int) -> float:
    """Resize factor of a box crop: longer side -> work_size, but a thin (edge-on) box keeps its
    shorter side >= work_size / 3 so the sliver's two sides stay apart (longer side capped at
    2.5 x work_size)."""
    scale = work_size / max(box_width, box_height)
    short = min(box_width, box_height)
    if short * scale < work_size / 3.0:
        scale = min(work_size / 3.0 / short, 2.5 * work_size / max(box_width, box_height))
    return scale


@dataclass
class BoxCrop:
    """The image a box is fitted on: the box plus box_margin, resized by (sx, sy) so the box's
    longer side is about work_size px; frame pixel (x, y) is crop pixel
    rescale_pixel_coords((x, y), sx, sy, x0, y0)."""

    crop: np.ndarray
    x0: int
    y0: int
    sx: float
    sy: float


def box_crop(gray: np.ndarray, box: tuple[float, float, float, float],
             params: EllipseFitParams) -> BoxCrop | None:
    """The crop box mode works on (None when the box leaves < 4 px of the image); benchmarks
    that run other detectors on the same pixels use it too."""
    x_min, y_min, x_max, y_max = box
    bw, bh = x_max - x_min, y_max - y_min
    h, w = gray.shape
    mx, my = params.box_margin * bw, params.box_margin * bh
    cx0, cy0 = max(0, int(math.floor(x_min - mx))), max(0, int(math.floor(y_min - my)))
    cx1, cy1 = min(w, int(math.ceil(x_max + mx))), min(h, int(math.ceil(y_max + my)))
    if cx1 - cx0 < 4 or cy1 - cy0 < 4:
        return None
    crop = gray[cy0:cy1, cx0:cx1]
    # Never make the crop absurdly large.
    scale = min(_work_scale(bw, bh, params.work_size), 2048.0 / max(crop.shape))
    if abs(scale - 1.0) > 1e-3:
        interp = cv2.INTER_AREA if scale < 1.0 else cv2.INTER_LINEAR
        crop = cv2.resize(crop, (max(4, round(crop.shape[1] * scale)),
                                 max(4, round(crop.shape[0] * scale))), interpolation=interp)
    return BoxCrop(crop, cx0, cy0, crop.shape[1] / (cx1 - cx0), crop.shape[0] / (cy1 - cy0))


def _detection_labels(box) -> dict:
    """The wheel label and cyclist group a WheelDetection box hands on to its ellipse."""
    if isinstance(box, WheelDetection):
        return {'wheel': box.wheel, 'cyclist_index': box.cyclist_index}
    return {'wheel': 0, 'cyclist_index': -1}


def fit_wheel_ellipse_detailed(image: np.ndarray, box, params: EllipseFitParams | None = None,
                               encoding: str | None = None) -> BoxFit:
    """The wheel's tyre ellipse in one box, or None with the reason (see module docstring).

    image: mono8 / bgr8 / rgb8 array, or a gray image prepared once per frame by to_gray.
    box: WheelDetection or (x_min, y_min, x_max, y_max) in pixels; it may extend past the image.
    Raises ValueError for a malformed image or box (wrong shape, non-finite, x_max < x_min).
    """
    params = params or EllipseFitParams()
    gray = to_gray(image, encoding)
    x_min, y_min, x_max, y_max = _box_tuple(box)
    if x_max < x_min or y_max < y_min:
        raise ValueError(f'box ({x_min}, {y_min}, {x_max}, {y_max}) has x_max < x_min or '
                         f'y_max < y_min')
    bw, bh = x_max - x_min, y_max - y_min
    if bw < 2 or bh < 2:
        return BoxFit(None, f'box {bw:.1f} x {bh:.1f} px is too small to hold a wheel')
    work = box_crop(gray, (x_min, y_min, x_max, y_max), params)
    if work is None:
        return BoxFit(None, 'box is outside the image (or leaves < 4 px of it)')
    crop, cx0, cy0, sx, sy = work.crop, work.x0, work.y0, work.sx, work.sy
    scale = 0.5 * (sx + sy)
    e = _edges(crop, params)
    min_minor = max(2.0, 0.5 * params.min_axis_ratio * params.work_size)
    scored = _candidates(e, params, box_mode=True, min_semi_minor=min_minor, diagonal_too=True)
    # Box prior: the ellipse's bounding box should overlap the detection box.
    box_work = rescale_pixel_coords([x_min, y_min, x_max, y_max], sx, sy, cx0, cy0)
    scored.geo, scored.support, scored.visible = _outlines_within_box(
        scored.geo, scored.support, scored.visible, e, box_work, params.min_support)
    iou, fits = _fits_box(scored.geo, scored.visible, box_work)
    # The best support x box IoU among candidates that could be picked (0 when none).
    best_prior = float(np.max(np.where(fits, scored.support * iou, 0.0), initial=0.0))
    if best_prior < BOX_FAMILY_BELOW:
        scored = _with_box_family(scored, e, box_work, min_minor, params)
        iou, fits = _fits_box(scored.geo, scored.visible, box_work)
    if not len(scored.geo):
        return BoxFit(None, f'no ellipse candidates from {scored.n_arcs} arcs', scored.n_arcs,
                      scored.n_candidates)
    usable = fits & (scored.support >= 0.8 * params.min_support)
    if not usable.any():
        return BoxFit(None, f'no candidate fits the box (best support '
                      f'{scored.support.max():.2f})', scored.n_arcs, scored.n_candidates)
    geo, support, iou = scored.geo[usable], scored.support[usable], iou[usable]
    prior = support * iou
    top = _distinct_best(geo, prior, 64)
    top = top[_cluster(geo[top], prior[top])[:N_REFINED]]
    geo, support, iou = geo[top], support[top], iou[top]
    geo, support, residual, visible = _refine_batch(geo, support, e, tol=1.5)
    geo, support, visible = _outlines_within_box(geo, support, visible, e, box_work,
                                                 params.min_support)
    iou, fits = _fits_box(geo, visible, box_work)
    score = support * iou / (1.0 + RESIDUAL_WEIGHT * residual)
    backed = ((support >= params.min_support)
              | ((support >= BOX_MATCH_SUPPORT_FACTOR * params.min_support)
                 & (iou >= BOX_MATCH_IOU)))
    good = backed & fits & (residual <= params.max_residual)         # working-image px
    if not good.any():
        k = int(np.argmax(support))  # say why the best-supported candidate failed
        failed = [name for name, ok in (
            (f'support {support[k]:.2f} < min_support {params.min_support:.2f} (or < '
             f'{BOX_MATCH_SUPPORT_FACTOR * params.min_support:.2f} with bounds matching the box)',
             backed[k]),
            (f'visible {visible[k]:.2f} < 0.5', visible[k] >= 0.5),
            (f'box IoU {iou[k]:.2f} < 0.3', iou[k] >= 0.3),
            ('overshoots the box', _box_overshoot(geo[k:k + 1], box_work)[0]
             <= MAX_BOX_OVERSHOOT),
            (f'residual {residual[k]:.2f} > {params.max_residual:.2f} px',
             residual[k] <= params.max_residual)) if not ok]
        return BoxFit(None, 'best candidate rejected: ' + '; '.join(failed), scored.n_arcs,
                      scored.n_candidates)
    best = int(np.argmax(np.where(good, score, -1.0)))
    # Tyre vs rim: prefer the largest well-supported ellipse concentric with the best one.
    # The tyre ring's two contours share centre and orientation; the outer one is 4-40 %
    # larger (tyre height over rim radius), grown alike along both axes (_tyre_minor).
    bcx, bcy, ba, bb, bang = geo[best]
    d_angle = np.abs((geo[:, 4] - bang + np.pi / 2) % np.pi - np.pi / 2)
    ratio = geo[:, 3] / geo[:, 2]
    concentric = (good & (np.hypot(geo[:, 0] - bcx, geo[:, 1] - bcy) <= 0.08 * bb + 1.0)
                  & (np.abs(geo[:, 3] - _tyre_minor(ba, bb, geo[:, 2])) <= 0.08 * geo[:, 2])
                  & ((d_angle <= 0.15) | (ratio > 0.9))
                  & (support >= OUTER_MIN_RELATIVE_SUPPORT * support[best])
                  & (geo[:, 2] >= 1.04 * ba) & (geo[:, 2] <= 1.4 * ba))
    concentric[best] = True
    area = geo[:, 2] * geo[:, 3]
    chosen = int(np.argmax(np.where(concentric, area, -1.0))) if concentric.any() else best
    final, final_support, final_residual = geo[chosen], support[chosen] * visible[chosen], \
        residual[chosen]
    outer = _outer_tyre_search(final, e)
    if outer is not None:
        final, final_support, final_residual = outer
    if _fills_box(final, box_work) < RIM_MAX_BOX_FILL_EDGE:
        # Inside the box: perhaps a rim whose tyre edge the ray search missed.
        grown = _grow_to_tyre(final, e, box_work)
        if grown is not None:
            final, final_support = grown[0], final_support * grown[1]
    stretched = _stretch_to_box(final, box_work)
    if stretched is not None:
        final, final_support = stretched[0], final_support * stretched[1]
    else:
        # Support and residual stay those of the pick, the least-squares fit to the same band.
        final = _fit_tyre_outline(final, e)
    ellipse = _to_ellipse(final, sx, sy, (cx0, cy0))
    result = WheelEllipse(ellipse, float(final_support), float(final_residual / scale),
                          **_detection_labels(box))
    return BoxFit(result, '', scored.n_arcs, scored.n_candidates)


def fit_wheel_ellipse(image: np.ndarray, box, params: EllipseFitParams | None = None,
                      encoding: str | None = None) -> WheelEllipse | None:
    """The tyre's outer ellipse in a wheel box, or None when no candidate is good enough."""
    return fit_wheel_ellipse_detailed(image, box, params, encoding).ellipse


def box_outline_ellipse(box, params: EllipseFitParams | None = None) -> WheelEllipse | None:
    """For a thin box no ellipse fits (an edge-on wheel): its inscribed upright ellipse, with
    support 0 and residual NaN, or None (a wider or shorter box, or box_fallback_max_ratio 0).
    The predictor takes such an ellipse with box_ellipse_noise_frac and no lean cue."""
    params = params or EllipseFitParams()
    x_min, y_min, x_max, y_max = _box_tuple(box)
    width, height = x_max - x_min, y_max - y_min
    if not (height >= MIN_WHEEL_BOX_PX and 0.0 < width < params.box_fallback_max_ratio * height):
        return None
    ellipse = Ellipse(0.5 * (x_min + x_max), 0.5 * (y_min + y_max), 0.5 * height, 0.5 * width,
                      0.5 * math.pi)
    return WheelEllipse(ellipse, 0.0, math.nan, **_detection_labels(box))


def wheel_ellipse_for_box(gray: np.ndarray, box, params: EllipseFitParams | None = None
                          ) -> WheelEllipse | None:
    """What the graph publishes for one box: its fitted ellipse, else a thin box's
    box_outline_ellipse, else None. gray: to_gray's image."""
    return fit_wheel_ellipse(gray, box, params) or box_outline_ellipse(box, params)


def fit_wheel_ellipses(image: np.ndarray, boxes: Sequence, params: EllipseFitParams | None = None,
                       encoding: str | None = None) -> list[WheelEllipse]:
    """wheel_ellipse_for_box for each box that has one; detection_index says which box."""
    gray = to_gray(image, encoding)
    out = []
    for index, box in enumerate(boxes):
        fitted = wheel_ellipse_for_box(gray, box, params)
        if fitted is not None:
            fitted.detection_index = index
            out.append(fitted)
    return out


def _box_overshoot(geo: np.ndarray, box: np.ndarray) -> np.ndarray:
    """How much larger than the box each ellipse's bounds are: the larger of bounds width / box
    width and bounds height / box height."""
    hw, hh = _half_extents(geo)
    return np.maximum(2 * hw / max(box[2] - box[0], 1e-9), 2 * hh / max(box[3] - box[1], 1e-9))


def _bbox_iou(geo: np.ndarray, box: np.ndarray) -> np.ndarray:
    cx, cy = geo[:, 0], geo[:, 1]
    hw, hh = _half_extents(geo)
    ix = np.clip(np.minimum(cx + hw, box[2]) - np.maximum(cx - hw, box[0]), 0, None)
    iy = np.clip(np.minimum(cy + hh, box[3]) - np.maximum(cy - hh, box[1]), 0, None)
    inter = ix * iy
    union = 4 * hw * hh + (box[2] - box[0]) * (box[3] - box[1]) - inter
    return inter / np.maximum(union, 1e-9)
