"""Procedural, deterministic surface textures at a fixed physical scale (DESIGN.md §2).

``generate_texture(kind, width_m, height_m, seed)`` returns a uint8 RGB image covering one
whole surface, so nothing is tiled (regular tiling would give a feature matcher repeated,
ambiguous corners). Every size below is in metres and converted with ``texels_per_m``, so
features keep their physical size. Every random layer draws from its own child generator and
every layout is drawn in metres, so one seed gives the same surface at any texel density (only
details smaller than a texel are clamped to one texel). Image row 0 is the top edge of the
surface (v = height_m), column 0 is u = 0. Everything except ``plain`` has high-contrast
corners at several scales.
"""

from __future__ import annotations

import hashlib
import math

import cv2
import numpy as np

from monoexplore.world.room import Texture

DEFAULT_TEXELS_PER_M = 160.0
_MAX_TEXELS = 64_000_000  # refuse absurd requests instead of exhausting memory

_WALL_COLOURS = np.array([[232, 229, 220], [225, 221, 206], [214, 216, 214], [218, 226, 232]])
_VIVID = np.array(
    [[200, 30, 35], [240, 190, 30], [30, 90, 180], [25, 140, 70], [245, 245, 240],
     [20, 20, 25], [230, 110, 20], [120, 40, 140], [60, 180, 200], [240, 150, 170]],
    dtype=np.float32,
)  # fmt: skip
_WOOD = np.array([[176, 128, 80], [150, 100, 58], [196, 156, 104], [118, 76, 46]])
_CARPET = np.array([[70, 84, 112], [120, 48, 52], [80, 96, 76], [92, 90, 88]])
_BRICK = np.array([[160, 70, 50], [178, 92, 60], [130, 58, 44], [150, 110, 90]])
_FABRIC = np.array(
    [[30, 40, 90], [170, 30, 40], [230, 225, 205], [30, 90, 60], [20, 20, 24], [200, 160, 40]]
)


def surface_seed(room_name: str, surface_id: str) -> int:
    """Stable 32-bit seed for one surface of one room (BLAKE2b, identical in every process)."""
    key = f"{room_name}\x1f{surface_id}".encode()
    return int.from_bytes(hashlib.blake2b(key, digest_size=8).digest()[:4], "little")


def generate_texture(
    kind: Texture,
    width_m: float,
    height_m: float,
    seed: int,
    texels_per_m: float = DEFAULT_TEXELS_PER_M,
) -> np.ndarray:
    """uint8 RGB image (round(height_m*tpm), round(width_m*tpm), 3) of texture ``kind``."""
    kind = Texture(kind)
    for name, value in (
        ("width_m", width_m),
        ("height_m", height_m),
        ("texels_per_m", texels_per_m),
    ):
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
            raise ValueError(
                f"generate_texture: {name} must be a positive finite number, got {value!r}"
            )
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"generate_texture: seed must be a non-negative integer, got {seed!r}")
    h, w = max(1, round(height_m * texels_per_m)), max(1, round(width_m * texels_per_m))
    if h * w > _MAX_TEXELS:
        raise ValueError(f"generate_texture: {w}x{h} texels is too large (max {_MAX_TEXELS})")
    rng = np.random.default_rng([int(seed), list(Texture).index(kind)])
    img = _GENERATORS[kind](rng, h, w, float(texels_per_m))
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)


# --- multi-scale noise -------------------------------------------------------------------------


def child(rng: np.random.Generator) -> np.random.Generator:
    """An independent generator for one layer; takes exactly one draw from ``rng``, so the
    parent's later draws do not depend on how much the layer consumed."""
    return np.random.default_rng(int(rng.integers(2**63)))


def value_noise(rng, shape, tpm: float, cell_m: float, cell_y_m: float | None = None):
    """Smooth Gaussian value noise (unit variance at grid nodes) whose blobs are ``cell_m``
    wide (and ``cell_y_m`` tall, for streaks); bicubic interpolation of a random grid."""
    rng = child(rng)
    h, w = shape
    cx, cy = max(cell_m * tpm, 1.0), max((cell_y_m or cell_m) * tpm, 1.0)
    gh, gw = math.ceil(h / cy) + 3, math.ceil(w / cx) + 3
    grid = rng.standard_normal((gh, gw), dtype=np.float32)
    size = (math.ceil(gw * cx), math.ceil(gh * cy))
    out = cv2.resize(grid, size, interpolation=cv2.INTER_CUBIC)
    y0, x0 = round(cy), round(cx)
    return out[y0 : y0 + h, x0 : x0 + w]


def fbm(rng, shape, tpm: float, cells_m, gains, cells_y_m=None):
    """Sum of value-noise octaves (sizes ``cells_m``), normalised to about unit variance."""
    cells_y_m = cells_y_m or cells_m
    total = np.zeros(shape, np.float32)
    for c, cy, g in zip(cells_m, cells_y_m, gains, strict=True):
        total += g * value_noise(rng, shape, tpm, c, cy)
    return total / math.sqrt(sum(g * g for g in gains))


def stamp_dots(img, rng, tpm: float, per_m2: float, radius_m, palette, lo: float, hi: float):
    """Scatter discs (radius uniform in ``radius_m``) at ``per_m2`` density, coloured from
    ``palette`` with brightness in [lo, hi]. Vectorised: one fancy-index write per radius."""
    rng = child(rng)
    h, w = img.shape[:2]
    n = int(rng.poisson(per_m2 * h * w / tpm**2))
    ys = (rng.random(n) * h).astype(np.int64)
    xs = (rng.random(n) * w).astype(np.int64)
    radii = np.rint(rng.uniform(*radius_m, n) * tpm).astype(int)
    cols = _jitter(rng, palette, n, lo, hi)
    for r in np.unique(radii):
        sel = radii == r
        dy, dx = np.mgrid[-r : r + 1, -r : r + 1]
        disc = dy**2 + dx**2 <= r * r + r
        yy = np.clip(ys[sel, None] + dy[disc][None, :], 0, h - 1)
        xx = np.clip(xs[sel, None] + dx[disc][None, :], 0, w - 1)
        img[yy, xx] = cols[sel][:, None, :]


def _jitter(rng, base, n, lo, hi):
    """``n`` colours: rows of ``base`` (picked at random) times a brightness factor in [lo, hi]."""
    base = np.asarray(base, np.float32)
    pick = base[rng.integers(0, len(base), n)]
    return pick * rng.uniform(lo, hi, (n, 1)) * rng.uniform(0.94, 1.06, (n, 3))


def _px(v_m: float, tpm: float) -> int:
    return round(v_m * tpm)


# --- kinds --------------------------------------------------------------------------------------


def _plain(rng, h, w, tpm):
    """Uniform colour with an extremely gentle (about 1 grey level) metre-scale shading."""
    base = _WALL_COLOURS[rng.integers(len(_WALL_COLOURS))] + rng.uniform(-4, 4, 3)
    shade = 1.2 * value_noise(rng, (h, w), tpm, 1.5)
    return base[None, None, :].astype(np.float32) + shade[..., None]


def _concrete(rng, h, w, tpm):
    """Grey multi-scale noise (80 cm .. 6 mm) with dark stains, pores and light aggregate."""
    grey = 140 + rng.uniform(-20, 20)
    field = fbm(rng, (h, w), tpm, (0.8, 0.25, 0.07, 0.02, 0.006), (1.0, 0.8, 0.7, 0.6, 0.45))
    stain = np.clip(value_noise(rng, (h, w), tpm, 0.35) - 1.0, 0.0, 1.5)
    lum = grey + 28 * field - 35 * stain
    img = lum[..., None] * np.array([1.0, 0.99, 0.955], np.float32)
    stamp_dots(img, rng, tpm, 260, (0.0015, 0.006), [[70, 70, 68]], 0.6, 1.3)
    stamp_dots(img, rng, tpm, 120, (0.002, 0.008), [[200, 198, 190]], 0.9, 1.1)
    return img


def _carpet(rng, h, w, tpm):
    """Multi-scale speckle: tufts (5 mm), blotches (2.5-40 cm) and coloured flecks."""
    base = _CARPET[rng.integers(len(_CARPET))].astype(np.float32)
    field = fbm(rng, (h, w), tpm, (0.4, 0.1, 0.025), (0.6, 0.8, 0.9))
    tufts = value_noise(rng, (h, w), tpm, 0.005)
    t = np.clip(0.5 + 0.2 * field + 0.22 * tufts, 0.0, 1.0)[..., None]
    img = base * (0.45 + 0.95 * t)
    accent = _VIVID[rng.integers(len(_VIVID), size=2)]
    stamp_dots(img, rng, tpm, 500, (0.002, 0.007), accent, 0.7, 1.1)
    stamp_dots(img, rng, tpm, 300, (0.002, 0.006), base[None] * 0.3, 0.6, 1.2)
    return img


def _stripe_colours(rng, length, tpm, palette):
    """Per-texel colours of random-width stripes (8 mm .. 12 cm, log-uniform): a tartan sett
    that never repeats."""
    n = math.ceil(length / (0.008 * tpm)) + 2
    widths = np.exp(rng.uniform(math.log(0.008), math.log(0.12), n)) * tpm
    edges = np.cumsum(widths) - rng.uniform(0, widths[0])
    idx = np.searchsorted(edges, np.arange(length) + 0.5)
    return _jitter(rng, palette, n + 1, 0.85, 1.15)[idx]


def _fabric(rng, h, w, tpm):
    """Woven plaid with random sett, thread streaks and soft folds."""
    palette = _FABRIC[rng.choice(len(_FABRIC), size=4, replace=False)]
    img = 0.5 * (
        _stripe_colours(rng, h, tpm, palette)[:, None] + _stripe_colours(rng, w, tpm, palette)[None]
    )
    threads = value_noise(rng, (h, w), tpm, 0.06, 0.003) + value_noise(
        rng, (h, w), tpm, 0.003, 0.06
    )
    folds = 1.0 + 0.08 * value_noise(rng, (h, w), tpm, 0.4, 0.8)
    return img * folds[..., None] + 9 * threads[..., None]


def _wood(rng, h, w, tpm):
    """Horizontal planks (9-20 cm) cut into boards with staggered seams; streaky grain, knots."""
    img = np.empty((h, w, 3), np.float32)
    base = _WOOD[rng.integers(len(_WOOD))]
    n = math.ceil(h / (0.09 * tpm)) + 1
    edges = np.rint(np.concatenate([[0.0], np.cumsum(rng.uniform(0.09, 0.2, n))]) * tpm)
    for top, bottom in zip(edges[:-1].astype(int), edges[1:].astype(int), strict=True):
        plank_rng = child(rng)
        if bottom > top and top < h:
            img[top:bottom] = _plank(plank_rng, min(bottom, h) - top, w, tpm, base)
    return img


def _plank(rng, ph, w, tpm, base):
    """One plank strip (ph, w, 3): boards of 0.5-2.2 m, per-board tone and grain direction,
    about 3 knots per m^2, dark seams of 3 mm."""
    grain = fbm(rng, (ph, w), tpm, (0.5, 0.15, 0.04), (1.0, 0.8, 0.6), (0.012, 0.004, 0.0015))
    lengths = rng.uniform(0.5, 2.2, math.ceil(w / (0.5 * tpm)) + 2) * tpm
    joints = np.cumsum(lengths) - rng.uniform(0, lengths[0])
    board = np.searchsorted(joints, np.arange(w) + 0.5)
    tone = _jitter(rng, [base], len(joints) + 1, 0.8, 1.15)
    flip = rng.choice([-1.0, 1.0], len(joints) + 1).astype(np.float32)
    strip = tone[board][None] * (1 + 0.34 * grain * flip[board][None])[..., None]
    for _ in range(rng.poisson(3.0 * ph * w / tpm**2)):
        _knot(strip, rng, tpm)
    seam = max(1, _px(0.003, tpm))
    dark = strip * 0.45
    strip[-seam:] = dark[-seam:]
    for x in joints[(joints > 0) & (joints < w)].astype(int):
        strip[:, x : x + seam] = dark[:, x : x + seam]
    return strip


def _knot(strip, rng, tpm):
    """A dark elliptical knot (1-3 cm) with a darker rim and a lighter heart."""
    ph, w = strip.shape[:2]
    c = (int(rng.random() * w), int(rng.random() * ph))
    ax = (max(1, _px(rng.uniform(0.015, 0.04), tpm)), max(1, _px(rng.uniform(0.008, 0.02), tpm)))
    colour = strip[c[1], c[0]] * rng.uniform(0.35, 0.55)
    cv2.ellipse(strip, c, ax, 0, 0, 360, colour.tolist(), -1, cv2.LINE_AA)
    cv2.ellipse(strip, c, ax, 0, 0, 360, (colour * 0.6).tolist(), max(1, _px(0.003, tpm)))
    inner = (max(1, ax[0] // 3), max(1, ax[1] // 3))
    cv2.ellipse(strip, c, inner, 0, 0, 360, (colour * 1.5).tolist(), -1)


def _brick(rng, h, w, tpm):
    """Stretcher bond: courses of 7.5 cm +-12 %, bricks of 21.5 cm +-15 % with random bond
    offsets, 7-13 mm mortar, per-brick colour and speckle. Positions accumulate in metres and
    are only rounded at the end, so the joint grid is not periodic at any texel density."""
    n_courses = math.ceil(h / (0.066 * tpm)) + 2
    heights = 0.075 * rng.uniform(0.88, 1.12, n_courses) * tpm
    tops = np.concatenate([[0.0], np.cumsum(heights)]) - rng.uniform(0, heights[0])
    rows, x = np.arange(h) + 0.5, np.arange(w) + 0.5
    course = np.searchsorted(tops, rows, side="right") - 1
    joint = np.maximum(rng.uniform(0.007, 0.013, n_courses) * tpm, 1.0)
    is_mortar = np.repeat(((rows - tops[course]) < joint[course])[:, None], w, axis=1)
    brick_id = np.empty((h, w), np.int64)
    n_ids = 0
    present = set(np.unique(course).tolist())
    for c in range(n_courses):
        lengths = (0.215 * rng.uniform(0.85, 1.15, math.ceil(w / (0.18 * tpm)) + 2)) * tpm
        ends = np.cumsum(lengths + joint[c]) - rng.uniform(0, lengths[0])
        k = np.searchsorted(ends, x)
        start = np.concatenate([[ends[0] - lengths[0] - joint[c]], ends])[k]
        n_ids += len(ends) + 1
        if c not in present:
            continue
        in_course = course == c
        brick_id[in_course] = n_ids - len(ends) - 1 + k[None, :]
        is_mortar[np.ix_(in_course, (x - start) < joint[c])] = True
    colours = _jitter(rng, _BRICK, n_ids, 0.65, 1.2)
    grain = 1 + 0.12 * fbm(rng, (h, w), tpm, (0.03, 0.008), (1.0, 0.7))
    img = colours[brick_id] * grain[..., None]
    mortar_lum = 150 + 14 * value_noise(rng, (h, w), tpm, 0.004)
    img[is_mortar] = mortar_lum[is_mortar][:, None] * np.array([1.0, 0.98, 0.94], np.float32)
    speckle = [[60, 40, 35], [190, 160, 140]]
    stamp_dots(img, rng, tpm, 350, (0.001, 0.003), speckle, 0.8, 1.2)
    return img


def _bookshelf(rng, h, w, tpm):
    """Shelf units (0.6-1.1 m wide, boards every 26-42 cm) filled with books of random widths,
    heights and colours with spine bands and title marks; dark back panel in the gaps."""
    img = _wood(rng, h, w, tpm)
    board = 0.02
    x0 = -rng.uniform(0.0, 0.5)
    while x0 * tpm < w:
        x1 = x0 + rng.uniform(0.6, 1.1)
        y0 = board
        while (y0 + 0.1) * tpm < h:
            y1 = y0 + rng.uniform(0.26, 0.42)
            _compartment(img, child(rng), tpm, (x0 + board, y0, x1, min(y1, h / tpm)))
            y0 = y1 + board
        x0 = x1
    return img


def _compartment(img, rng, tpm, box):
    """Fill one shelf compartment (x0, y0, x1, y1 in metres from the top-left) with books:
    log-uniform widths 1.5-6.5 cm, heights 60-95 % of the gap, a dark left edge, up to three
    spine bands and a dashed text-like title (vectorised over the compartment's texels)."""
    x0, y0, x1, y1 = box
    r0, r1, c0, c1 = (max(0, _px(v, tpm)) for v in (y0, y1, x0, x1))
    view = img[r0:r1, c0:c1]
    if view.shape[0] < 2 or view.shape[1] < 2:
        return
    view *= 0.25
    ch, cw = view.shape[:2]
    n = math.ceil((x1 - x0) / 0.015) + 2
    gap = rng.random(n) < 0.06
    widths = np.where(gap, rng.uniform(0.02, 0.12, n), np.exp(rng.uniform(-4.2, -2.73, n))) * tpm
    ends = np.cumsum(widths) + rng.uniform(0.0, 0.05 * tpm)
    k = np.minimum(np.searchsorted(ends, np.arange(cw) + 0.5), n - 1)
    heights = ch * rng.uniform(0.6, 0.95, n)
    t = (ch - np.arange(ch)[:, None]) / heights[k][None, :]  # 0 at the shelf, 1 at the book top
    body = (t <= 1.0) & ~gap[k][None, :]
    marks = np.zeros((ch, cw), bool)
    for _ in range(3):
        centre = np.where(rng.random(n) < 0.5, rng.uniform(0.8, 0.97, n), rng.uniform(0.03, 0.2, n))
        half = np.where(rng.random(n) < 0.45, rng.uniform(0.002, 0.006, n) * tpm / heights, -1.0)
        marks |= np.abs(t - centre[k][None, :]) < half[k][None, :]
    u = (np.arange(cw) + 0.5 - (ends - widths)[k]) / widths[k]
    n_cells = math.ceil((y1 - y0) / 0.01) + 1  # 1 cm title marks, counted from the shelf up
    cell = np.clip(((ch - np.arange(ch) - 0.5) / (0.01 * tpm)).astype(int), 0, n_cells - 1)
    dashes = rng.random((n, n_cells)) < 0.6
    title = (
        dashes[k[None, :], cell[:, None]] & (t > 0.3) & (t < 0.75) & ((u > 0.3) & (u < 0.7))[None]
    )
    marks |= title & (rng.random(n) < 0.85)[k][None, :]
    colours = _jitter(rng, _VIVID, n, 0.5, 1.05)
    ink = _VIVID[rng.integers(len(_VIVID), size=n)]
    spine = np.where(marks[..., None], ink[k][None], colours[k][None])
    edge = (u * widths[k] < max(1.0, 0.002 * tpm))[None, :, None]
    spine = np.where(edge, spine * 0.3, spine)
    view[:] = np.where(body[..., None], spine, view)


def _rect(img, tpm, x0, y0, x1, y1, colour):
    cv2.rectangle(img, (_px(x0, tpm), _px(y0, tpm)), (_px(x1, tpm) - 1, _px(y1, tpm) - 1),
                  [float(c) for c in colour], -1)  # fmt: skip


def _poster(rng, h, w, tpm):
    """A plain-ish wall covered (most of it) with framed posters laid out in columns."""
    img = _plain(rng, h, w, tpm) + 2.5 * value_noise(rng, (h, w), tpm, 0.05)[..., None]
    wm, hm = w / tpm, h / tpm
    x = rng.uniform(0.02, 0.15)
    while x < wm - 0.12:
        cw = min(rng.uniform(0.45, 1.2), wm - x - 0.02)
        y = rng.uniform(0.03, 0.25)
        while y < hm - 0.12:
            ph = min(
                cw * rng.choice([1.414, 0.707, 1.0, 1.25]) * rng.uniform(0.85, 1.1), hm - y - 0.03
            )
            pw = cw * rng.uniform(0.85, 1.0)
            px = x + rng.uniform(0.0, cw - pw)
            r0, r1, c0, c1 = _px(y, tpm), _px(y + ph, tpm), _px(px, tpm), _px(px + pw, tpm)
            poster_rng = child(rng)
            if r1 - r0 >= 4 and c1 - c0 >= 4:
                _poster_content(img[r0:r1, c0:c1], poster_rng, tpm)
            y += ph + rng.uniform(0.04, 0.22)
        x += cw + rng.uniform(0.04, 0.22)
    return img


_FONTS = (cv2.FONT_HERSHEY_SIMPLEX, cv2.FONT_HERSHEY_DUPLEX, cv2.FONT_HERSHEY_TRIPLEX)
_LETTERS = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789"


def _text_line(mask, rng, tpm, x_m, y_m, letter_m):
    """Random words of letter height ``letter_m``, baseline at (x_m, y_m), into a uint8 mask
    (OpenCV's putText draws only on 8-bit images)."""
    words = [
        "".join(rng.choice(list(_LETTERS), rng.integers(2, 10))) for _ in range(rng.integers(2, 8))
    ]
    font = int(rng.choice(_FONTS))
    scale = letter_m * tpm / cv2.getTextSize("H", font, 1.0, 1)[0][1]
    thick = max(1, round(letter_m * tpm / 9))
    org = (_px(x_m, tpm), _px(y_m, tpm))
    cv2.putText(mask, " ".join(words), org, font, scale, 255, thick, cv2.LINE_AA)


def _poster_content(sub, rng, tpm):
    """Fill a poster (view into the wall image): background, shapes or photo-like blobs, a
    title and body text, then a frame."""
    ph, pw = sub.shape[0] / tpm, sub.shape[1] / tpm
    palette = _VIVID[rng.choice(len(_VIVID), size=4, replace=False)]
    sub[:] = palette[0]
    if rng.random() < 0.4:  # photo-like: colour regions of several sizes
        t = fbm(rng, sub.shape[:2], tpm, (0.25, 0.08, 0.025), (1.0, 0.7, 0.5))
        sub[:] = np.where((t > 0)[..., None], palette[1], palette[2]) * (1 + 0.25 * t[..., None])
    for _ in range(rng.integers(3, 14)):
        _shape(sub, rng, tpm, palette[rng.integers(4)], ph, pw)
    ink = palette[3] if rng.random() < 0.5 else _VIVID[5]
    mask = np.zeros(sub.shape[:2], np.uint8)
    _text_line(mask, rng, tpm, 0.04 * pw, 0.12 * ph, rng.uniform(0.03, 0.08))
    for k in range(rng.integers(2, 9)):
        _text_line(mask, rng, tpm, 0.05 * pw, ph * (0.6 + 0.05 * k), rng.uniform(0.012, 0.025))
    alpha = (mask.astype(np.float32) / 255.0)[..., None]
    sub[:] = sub * (1.0 - alpha) + ink * alpha
    frame = _VIVID[rng.choice([4, 5])] if rng.random() < 0.8 else _WOOD[0]
    thick = max(1, _px(rng.uniform(0.012, 0.035), tpm))
    cv2.rectangle(sub, (0, 0), (sub.shape[1] - 1, sub.shape[0] - 1), frame.tolist(), thick)


def _shape(sub, rng, tpm, colour, ph, pw):
    """One filled circle, rectangle or triangle, 3-40 % of the poster size."""
    size = min(ph, pw) * rng.uniform(0.03, 0.4)
    cx, cy = rng.uniform(0, pw), rng.uniform(0, ph)
    colour = [float(c) for c in colour]
    kind = rng.integers(3)
    if kind == 0:
        cv2.circle(
            sub, (_px(cx, tpm), _px(cy, tpm)), max(1, _px(size / 2, tpm)), colour, -1, cv2.LINE_AA
        )
    elif kind == 1:
        _rect(sub, tpm, cx, cy, cx + size * rng.uniform(0.3, 2.0), cy + size, colour)
    else:
        pts = (np.array([cx, cy]) + rng.uniform(-size, size, (3, 2))) * tpm
        cv2.fillPoly(sub, [np.rint(pts).astype(np.int32)], colour, cv2.LINE_AA)


_GENERATORS = {
    Texture.PLAIN: _plain,
    Texture.POSTER: _poster,
    Texture.WOOD: _wood,
    Texture.BRICK: _brick,
    Texture.FABRIC: _fabric,
    Texture.CARPET: _carpet,
    Texture.CONCRETE: _concrete,
    Texture.BOOKSHELF: _bookshelf,
}
