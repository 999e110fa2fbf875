/* gd_keypoints.c - keypoint post-processing in integers only (no floating point, no 64-bit
 * division, at most 1 KiB of stack per function).
 *
 * Levels L = q + 128 (0..255). NMS: p survives when every q != p in its clipped window has
 * L[q] < L[p], or L[q] == L[p] and q comes after p in raster order; L == offset never
 * survives. Two survivors are more than `radius` apart, so at most
 * ceil(H / (r + 1)) * ceil(W / (r + 1)) pixels survive: the per-level counts fit uint16
 * (checked in Python, codegen/postprocess.py). Ranking by level descending, ties by raster
 * index ascending: a histogram of the 256 levels finds the cut level, turns into the start
 * offsets of each level in place, and one raster pass drops every survivor into its slot
 * (a stable counting sort, no recursion, no allocation).
 *
 * Adaptive statistic floor(sum of the k largest levels / k): a 16-bin histogram (counts and
 * sums) of the high nibble finds the bin holding the k-th largest level, a second one of the
 * low nibble inside that bin the level itself (two passes over the map, 256 bytes of bins);
 * the sums stay below count * 255, int32 for maps under 2^23 pixels.
 *
 * Descriptors (Q15): acc in int32 (weights <= (2 cell)^2 = 256, |D| <= 255: |acc| <= 65280),
 * each row scaled by 2^s, the largest s with max|acc| 2^s <= 65280 (so a row of small values
 * keeps 15 bits in its norm), ss = sum (acc 2^s)^2 in uint64 (multiplications, additions and
 * shifts only), n = floor(sqrt(ss)) by the bit-by-bit method (shifts and compares), and
 *     desc = sign(acc) * floor((2 |acc| 2^s 2^15 + n) / (2 n)),  clamped to [-32767, 32767],
 * one unsigned 32-bit division (2 * 65280 * 2^15 + n < 2^32); all zeros when ss == 0.
 */
#include "gd_keypoints.h"

#define GD_KP_DESC_BITS 15
#define GD_KP_DESC_MAX 32767
#define GD_KP_ACC_MAX 65280u

static int32_t level_at(const int8_t *heat, int32_t w, int32_t x, int32_t y)
{
    return (int32_t)heat[(size_t)y * (size_t)w + (size_t)x] + 128;
}

static int survives(const gd_kp_params_t *p, const int8_t *heat, int32_t x, int32_t y, int32_t level)
{
    int32_t dy, dx;
    if (level <= p->offset) {
        return 0;
    }
    for (dy = -p->radius; dy <= p->radius; ++dy) {
        const int32_t yy = y + dy;
        if (yy < 0 || yy >= p->height) {
            continue;
        }
        for (dx = -p->radius; dx <= p->radius; ++dx) {
            const int32_t xx = x + dx;
            int32_t other;
            if (xx < 0 || xx >= p->width || (dy == 0 && dx == 0)) {
                continue;
            }
            other = level_at(heat, p->width, xx, yy);
            if ((dy < 0 || (dy == 0 && dx < 0)) ? (other >= level) : (other > level)) {
                return 0;
            }
        }
    }
    return 1;
}

static int candidate(const gd_kp_params_t *p, const int8_t *heat, int32_t x, int32_t y, int32_t min_level,
                     int32_t *level)
{
    if (x < p->border || x >= p->width - p->border || y < p->border || y >= p->height - p->border) {
        return 0;
    }
    *level = level_at(heat, p->width, x, y);
    return *level >= min_level && survives(p, heat, x, y, *level);
}

/* Of the levels whose high nibble is `high` (all levels when high < 0), binned by their low
 * (high) nibble: the bin holding the `left`-th largest; the bins above it are taken, their
 * levels added to `sum` and their counts taken off `left`. */
static int32_t nibble_cut(const int8_t *heat, int32_t count, int32_t high, int32_t *left, int32_t *sum)
{
    int32_t hist[16] = {0}, total[16] = {0};
    int32_t i, bin;
    for (i = 0; i < count; ++i) {
        const int32_t level = (int32_t)heat[i] + 128;
        if (high >= 0 && (level >> 4) != high) {
            continue;
        }
        bin = (high < 0) ? (level >> 4) : (level & 15);
        hist[bin]++;
        total[bin] += level;
    }
    for (bin = 15; bin > 0 && hist[bin] < *left; --bin) {
        *left -= hist[bin];
        *sum += total[bin];
    }
    return bin;
}

int32_t gd_kp_top_pixel_mean(const int8_t *heat, int32_t count, int32_t k)
{
    int32_t left = k, sum = 0;
    const int32_t high = nibble_cut(heat, count, -1, &left, &sum);
    const int32_t low = nibble_cut(heat, count, high, &left, &sum);
    sum += left * ((high << 4) + low);
    return sum / k;  /* k >= 1, sum >= 0: division floors */
}

int32_t gd_kp_ema(int32_t previous, int32_t statistic, int32_t first)
{
    return first ? statistic : (9 * previous + statistic) / 10;  /* both >= 0: division floors */
}

int32_t gd_kp_detect(const gd_kp_params_t *p, const int8_t *heat, int32_t min_level, gd_keypoint_t *out)
{
    uint16_t slot[256] = {0};  /* survivors per level, then the next free slot of each level */
    int32_t x, y, level, cut, above = 0, room, n = 0;
    for (y = 0; y < p->height; ++y) {
        for (x = 0; x < p->width; ++x) {
            if (candidate(p, heat, x, y, min_level, &level)) {
                slot[level]++;
            }
        }
    }
    /* cut: the lowest level that still gets (some of) its survivors into the top K */
    for (cut = 255; cut > 0; --cut) {
        if (above + slot[cut] >= p->top_k) {
            break;
        }
        above += slot[cut];
    }
    room = (above + slot[cut] >= p->top_k) ? p->top_k - above : slot[cut];
    for (level = 255; level >= 0; --level) {
        const int32_t taken = (level > cut) ? slot[level] : ((level == cut) ? room : 0);
        slot[level] = (uint16_t)n;
        n += taken;
    }
    /* second pass: only levels >= cut can be taken, so they are tested first (the NMS of the
       others is not needed again) */
    min_level = (cut > min_level) ? cut : min_level;
    for (y = 0; y < p->height; ++y) {
        for (x = 0; x < p->width; ++x) {
            if (candidate(p, heat, x, y, min_level, &level)) {
                int32_t i;
                if (level == cut) {
                    if (room == 0) {
                        continue;
                    }
                    room--;
                }
                i = slot[level]++;
                out[i].x = x;
                out[i].y = y;
                out[i].level = level;
            }
        }
    }
    return n;
}

/* Bilinear taps along one axis at u = (coord + 0.5) / cell - 0.5 with denominator 2 cell. */
static void axis_taps(int32_t coord, int32_t cell, int32_t size, int32_t *i0, int32_t *i1, int32_t *w0, int32_t *w1)
{
    const int32_t n = 2 * coord + 1 - cell;
    const int32_t den = 2 * cell;
    int32_t q = n / den;
    int32_t f;
    if (n < 0 && q * den != n) {
        q -= 1;  /* floor division for negative n */
    }
    f = n - den * q;
    *i0 = gd_clamp(q, 0, size - 1);
    *i1 = gd_clamp(q + 1, 0, size - 1);
    *w0 = den - f;
    *w1 = f;
}

/* The bilinear sampling of one image pixel in the descriptor map (NHWC: [hc][wc][d]): the four
 * taps' first channels and their weights, computed once per keypoint. */
typedef struct {
    const int8_t *tap[4];
    int32_t weight[4];
    int32_t cell, zp;
} gd_kp_sampler_t;

static void sampler_at(gd_kp_sampler_t *s, const int8_t *desc, int32_t d, int32_t hc, int32_t wc, int32_t cell,
                       int32_t zp, int32_t x, int32_t y)
{
    int32_t x0, x1, wx0, wx1, y0, y1, wy0, wy1;
    s->cell = cell;
    s->zp = zp;
    if (cell == 1) {
        s->tap[0] = desc + ((size_t)y * (size_t)wc + (size_t)x) * (size_t)d;
        return;
    }
    axis_taps(x, cell, wc, &x0, &x1, &wx0, &wx1);
    axis_taps(y, cell, hc, &y0, &y1, &wy0, &wy1);
    s->tap[0] = desc + ((size_t)y0 * (size_t)wc + (size_t)x0) * (size_t)d;
    s->tap[1] = desc + ((size_t)y0 * (size_t)wc + (size_t)x1) * (size_t)d;
    s->tap[2] = desc + ((size_t)y1 * (size_t)wc + (size_t)x0) * (size_t)d;
    s->tap[3] = desc + ((size_t)y1 * (size_t)wc + (size_t)x1) * (size_t)d;
    s->weight[0] = wy0 * wx0;
    s->weight[1] = wy0 * wx1;
    s->weight[2] = wy1 * wx0;
    s->weight[3] = wy1 * wx1;
}

/* Channel c at the sampler's pixel. */
static int32_t sample(const gd_kp_sampler_t *s, int32_t c)
{
    int32_t acc;
    if (s->cell == 1) {
        return (int32_t)s->tap[0][c] - s->zp;
    }
    acc = s->weight[0] * ((int32_t)s->tap[0][c] - s->zp);
    acc += s->weight[1] * ((int32_t)s->tap[1][c] - s->zp);
    acc += s->weight[2] * ((int32_t)s->tap[2][c] - s->zp);
    acc += s->weight[3] * ((int32_t)s->tap[3][c] - s->zp);
    return acc;
}

static int16_t q15_ratio(int32_t a, uint32_t norm)
{
    const uint32_t mag = (uint32_t)((a < 0) ? -a : a);
    uint32_t q = ((mag << (GD_KP_DESC_BITS + 1)) + norm) / (2u * norm);
    if (q > GD_KP_DESC_MAX) {
        q = GD_KP_DESC_MAX;
    }
    return (int16_t)((a < 0) ? -(int32_t)q : (int32_t)q);
}

void gd_kp_describe(const int8_t *desc, int32_t d, int32_t hc, int32_t wc, int32_t cell, int32_t zp,
                    const gd_keypoint_t *kps, int32_t n, int16_t *out)
{
    int32_t k, c;
    for (k = 0; k < n; ++k) {
        uint64_t ss = 0;
        uint32_t norm, peak = 0;
        int32_t shift = 0;
        gd_kp_sampler_t s;
        sampler_at(&s, desc, d, hc, wc, cell, zp, kps[k].x, kps[k].y);
        for (c = 0; c < d; ++c) {
            const int32_t a = sample(&s, c);
            const uint32_t mag = (uint32_t)((a < 0) ? -a : a);
            ss += (uint64_t)((int64_t)a * (int64_t)a);
            peak = (mag > peak) ? mag : peak;
        }
        /* Scale the row by 2^shift so its largest value lies in (32640, 65280]: the floor of the
           integer square root then errs by less than 2^-15 of the norm (a small row, cell 1,
           would otherwise come out up to 1 % long). The ratios are unchanged; ss scales by 4^shift. */
        while (peak != 0u && 2u * peak <= GD_KP_ACC_MAX) {
            peak *= 2u;
            ++shift;
        }
        ss <<= 2 * shift;
        norm = (uint32_t)gd_isqrt_u64(ss);
        for (c = 0; c < d; ++c) {
            const int32_t a = sample(&s, c) * ((int32_t)1 << shift);
            out[(size_t)k * (size_t)d + (size_t)c] = (norm == 0) ? (int16_t)0 : q15_ratio(a, norm);
        }
    }
}
