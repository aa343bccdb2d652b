/* Image filters: NL-means and its joint and variance-aware variants (pyrt/denoise.py drives
 * them and documents the formulas). Their own program, built once per device (pyrt/program.py
 * denoise_source), not part of a scene's render program. kernels/common.h comes first, as in
 * the render program; the filters' math is on 8-pixel vectors and uses none of its functions
 * so far. The CPU test of dn_load is the one of common.h's prefetch_bytes.
 *
 * Patch distances come from separable box filters over offset images: for an offset o of the
 * search window, the per-pixel distance image d_o(p) between p and p + o is summed over the patch
 * in x and then in y, turned into a weight and accumulated. A work-item owns a tile of pixels
 * and runs a batch of offsets over it: for each offset it walks the tile's rows (and f rows above
 * and below), computes a row of d_o 8 pixels at a time, sums it over the patch in x into a ring
 * of the last 2f + 1 rows and sums the ring in y for each output row. The sums over the patch
 * are direct, not running sums: a running sum that adds and later subtracts a firefly's distance
 * (1e6 and more) would leave the rounding error of that in every later pixel of the tile.
 *
 * Borders are clamp-to-edge: the pad kernels write every input as planar float planes padded
 * with the nearest edge pixel, wide enough that no window or patch around a tile reads past
 * them, so the filters need no bounds checks. Accumulators (weight sum and weighted colour per
 * pixel) live in global memory, each pixel touched by one work-item only. The centre pixel's
 * weight is exactly 1 in every filter (its distance to itself is at most 0): dn_init writes it
 * as the accumulators' start, the offset kernels skip o = 0, and no weight sum is below 1.
 */

#define DENOISE_MAX_PATCH_RADIUS 8 /* pyrt/denoise.py MAX_PATCH_RADIUS */
#define DENOISE_MAX_EXTRA 8        /* ceil(MAX_SEARCH_RADIUS / 8): see dn_pair_one */
#ifndef DENOISE_MAX_TILE_W
#define DENOISE_MAX_TILE_W 128 /* pyrt/denoise.py sets it: the widest tile of the device */
#endif
#define DENOISE_HALO 8             /* columns of d_o computed left and right of a row (>= f) */
#define DN_RING_ROWS (2 * DENOISE_MAX_PATCH_RADIUS + 1)

/* A per-pixel normalized distance (vnlm) above this is as good as infinite; the clamp also turns
 * the NaN of inf - inf into a large distance (fmin returns its non-NaN argument). */
#define DN_DIST_MAX 1.0e4f

/* exp(-x) for a weight: 0 from x = 64 on (e^-64 = 1.6e-28 next to the centre's weight 1 is far
 * below float resolution), so no weight and no weighted colour reaches the denormal range, whose
 * arithmetic is microcoded on x86 (measured: a fifth of the joint filter's time on random
 * images, whose weights are mostly tiny). */
#define DN_EXP_CUTOFF 64.0f
inline float8 dn_weight(float8 x) {
    return select(exp(-fmin(x, DN_EXP_CUTOFF)), (float8)(0.0f), x >= DN_EXP_CUTOFF);
}

/* Where an image's planes begin: the padded image has pad_x columns and pad_y rows of clamped
 * border before pixel (0, 0); the accumulators are unpadded planes of the tile grid. */
typedef struct DnGeometry {
    int pw;    /* padded row length */
    int plane; /* floats per padded plane */
    int pad_x;
    int pad_y;
    int acc_w; /* row length of the accumulator planes */
    int acc_plane;
    int tile_w; /* pixels per work-item (tile_w a multiple of 8, at most DENOISE_MAX_TILE_W) */
    int tile_h;
    int history_rows; /* nlm/jnlm: r + 1 weight rows kept per offset (dn_pair_one) */
} DnGeometry;

inline DnGeometry dn_geometry(int4 g, int2 a) {
    DnGeometry d;
    d.pw = g.x;
    d.plane = g.y;
    d.pad_x = g.z;
    d.pad_y = g.w;
    d.acc_w = a.x;
    d.acc_plane = a.y;
    d.tile_w = d.tile_h = d.history_rows = 0;
    return d;
}

/* The geometry of a filter's launch: the tile is an argument, so that one program serves every
 * tile shape (the tests use small ones) and private arrays are sized by the widest. */
inline DnGeometry dn_tiled(int4 g, int2 a, int4 tile) {
    DnGeometry d = dn_geometry(g, a);
    d.tile_w = tile.x;
    d.tile_h = tile.y;
    d.history_rows = tile.z;
    return d;
}

/* Padded-plane index of image pixel (x, y). */
inline int dn_at(DnGeometry g, int x, int y) { return (y + g.pad_y) * g.pw + x + g.pad_x; }

/* 8 floats from any float address. On a CPU (PoCL) by a pointer to a float8 of float alignment,
 * one unaligned load: PoCL's vload8 of global memory was assembled from 2-float loads (measured:
 * the joint filter 15-20% slower). Elsewhere vload8, which every OpenCL compiler knows. */
#if defined(__x86_64__) || defined(__aarch64__)
typedef float8 dn_float8u __attribute__((aligned(4)));
inline float8 dn_load(__global const float* p, int i) { return *(__global const dn_float8u*)(p + i); }
#else
inline float8 dn_load(__global const float* p, int i) { return vload8(0, p + i); }
#endif

/* nlm's and jnlm's colour distance of one channel, 8 pixels: (u - v)^2, or with `relative`
 * (u - v)^2 / (RELATIVE_EPSILON + u^2 + v^2), the relMSE-like distance that makes the strength
 * a relative difference (pyrt/denoise.py: a dark wall's noise then counts against its own
 * brightness, not in radiance units that a bright region sets). */
inline float8 dn_channel_dist2(float8 u, float8 v, bool relative) {
    float8 e = u - v;
    return relative ? e * e / (RELATIVE_EPSILON + fma(u, u, v * v)) : e * e;
}

/* The colour distance summed over the channels, 8 pixels: planes at c and at c + shift. */
inline float8 dn_color_dist2(__global const float* img, int c, int shift, int plane,
                             bool relative) {
    float8 s = dn_channel_dist2(dn_load(img, c), dn_load(img, c + shift), relative);
    s += dn_channel_dist2(dn_load(img, c + plane), dn_load(img, c + plane + shift), relative);
    return s + dn_channel_dist2(dn_load(img, c + 2 * plane), dn_load(img, c + 2 * plane + shift),
                                relative);
}

/* Squared RGB difference summed over the channels, 8 pixels: planes at c and at c + shift. */
inline float8 dn_rgb_dist2(__global const float* img, int c, int shift, int plane) {
    float8 e = dn_load(img, c) - dn_load(img, c + shift);
    float8 s = e * e;
    e = dn_load(img, c + plane) - dn_load(img, c + plane + shift);
    s = fma(e, e, s);
    e = dn_load(img, c + 2 * plane) - dn_load(img, c + 2 * plane + shift);
    return fma(e, e, s);
}

/* acc (4 planes: weight, R, G, B) += w, w * rgb for 8 pixels. */
inline void dn_accumulate(__global float* acc, int at, int plane, float8 w, float8 r, float8 g,
                          float8 b) {
    __global float* p = acc + at;
    vstore8(vload8(0, p) + w, 0, p);
    vstore8(fma(w, r, vload8(0, p + plane)), 0, p + plane);
    vstore8(fma(w, g, vload8(0, p + 2 * plane)), 0, p + 2 * plane);
    vstore8(fma(w, b, vload8(0, p + 3 * plane)), 0, p + 3 * plane);
}

/* Horizontal patch sums of nv vectors of a distance row: h[v] = sum over t in [-f, f] of
 * d[8 v + t] (d starts DENOISE_HALO columns left of the first output column). Two vectors at a
 * time, each as two partial sums: four independent chains of adds instead of one (nv may be
 * odd: h and d have room for one vector more). */
inline void dn_box_row(const float* d, float* h, int nv, int f) {
    const float* c = d + DENOISE_HALO - f;
    for (int v = 0; v < nv; v += 2, c += 16) {
        float8 s0 = vload8(0, c), s1 = vload8(0, c + 8), t0 = 0.0f, t1 = 0.0f;
        int t = 1;
        for (; t < 2 * f; t += 2) {
            s0 += vload8(0, c + t);
            s1 += vload8(0, c + 8 + t);
            t0 += vload8(0, c + t + 1);
            t1 += vload8(0, c + 9 + t);
        }
        if (t == 2 * f) {
            s0 += vload8(0, c + t);
            s1 += vload8(0, c + 8 + t);
        }
        vstore8(s0 + t0, v, h);
        vstore8(s1 + t1, v + 1, h);
    }
}

/* Vertical patch sums of nv vectors over the ring of the last `rows` horizontal sums (rows
 * `stride` floats apart), the same way: s[v] = sum over the ring of vector v. */
inline void dn_ring_sums(const float* ring, int stride, int rows, int nv, float* s) {
    for (int v = 0; v < nv; v += 2) {
        float8 s0 = vload8(v, ring), s1 = vload8(v + 1, ring), t0 = 0.0f, t1 = 0.0f;
        int t = 1;
        for (; t + 1 < rows; t += 2) {
            s0 += vload8(v, ring + t * stride);
            s1 += vload8(v + 1, ring + t * stride);
            t0 += vload8(v, ring + (t + 1) * stride);
            t1 += vload8(v + 1, ring + (t + 1) * stride);
        }
        if (t < rows) {
            s0 += vload8(v, ring + t * stride);
            s1 += vload8(v + 1, ring + t * stride);
        }
        vstore8(s0 + t0, v, s);
        vstore8(s1 + t1, v + 1, s);
    }
}

/* ---- Border padding and per-pixel preparation (one work-item per padded pixel) ---- */

inline int2 dn_source(DnGeometry g, int width, int height) {
    int x = (int)get_global_id(0) - g.pad_x, y = (int)get_global_id(1) - g.pad_y;
    return (int2)(clamp(x, 0, width - 1), clamp(y, 0, height - 1));
}

/* planes[first_plane + c] = scale * src[..., c] of an (H, W, 3) image, clamp-to-edge outside it;
 * nonneg: negative values (a variance's rounding) become 0. */
__kernel void dn_pad3(__global const float* src, __global float* planes, int first_plane,
                      int4 geometry, int width, int height, float scale, int nonneg) {
    DnGeometry g = dn_geometry(geometry, (int2)(0, 0));
    int X = get_global_id(0), Y = get_global_id(1);
    if (X >= g.pw || Y * g.pw + X >= g.plane) return;
    int2 s = dn_source(g, width, height);
    float3 v = scale * vload3(s.y * width + s.x, src);
    if (nonneg) v = fmax(v, 0.0f);
    int i = first_plane * g.plane + Y * g.pw + X;
    planes[i] = v.x;
    planes[i + g.plane] = v.y;
    planes[i + 2 * g.plane] = v.z;
}

/* Normals as 4-vectors whose dot product is the cosine the joint filter wants: a normal of
 * length above 1e-6 becomes (n / |n|, 0); a zero normal (a pixel that saw no surface) becomes
 * (0, 0, 0, 1), so two such pixels have cosine 1 and one of them against a surface cosine 0. */
__kernel void dn_pad_normal4(__global const float* src, __global float* planes, int4 geometry,
                             int width, int height) {
    DnGeometry g = dn_geometry(geometry, (int2)(0, 0));
    int X = get_global_id(0), Y = get_global_id(1);
    if (X >= g.pw || Y * g.pw + X >= g.plane) return;
    int2 s = dn_source(g, width, height);
    float3 n = vload3(s.y * width + s.x, src);
    float len2 = dot(n, n);
    float4 u = len2 > 1e-12f ? (float4)(n * rsqrt(len2), 0.0f) : (float4)(0.0f, 0.0f, 0.0f, 1.0f);
    int i = Y * g.pw + X;
    planes[i] = u.x;
    planes[i + g.plane] = u.y;
    planes[i + 2 * g.plane] = u.z;
    planes[i + 3 * g.plane] = u.w;
}

/* The feature normalization of Rousselle, Manzi and Zwicker 2013 ("Robust denoising using
 * feature and color information", their Phi_j): 1 / (k_f^2 max(tau, Var_j[p], |grad_j[p]|^2))
 * per channel, a negative variance counting as 0. The squared gradient is, in x and in y, the
 * smaller of the two squared one-sided differences, on the image clamped to its edge: a clean
 * step (an object's outline in the albedo or the normal) gets no gradient on either side, so it
 * keeps its full feature distance, while a smooth ramp (a curved surface's normal) is measured
 * against its own slope. That is the discrete form of an independent implementation of RMZ
 * 2013 (ETH's "advanced-denoising-mcrenderings", flt.cpp compute_gradient); a central
 * difference, used before, gave both sides of a step a gradient of (step / 2)^2, which caps
 * the feature distance across any step at 4 / k_f^2. The same implementation has k_f = 0.6,
 * tau = 1e-3 and epsilon = 1e-10, pyrt's defaults (pyrt/denoise.py). Written for the whole
 * padded plane (outside the image: its clamped pixel's value). */
inline float3 dn_gradient2(float3 c, float3 a, float3 b) {
    float3 da = c - a, db = c - b;
    return fmin(da * da, db * db);
}

__kernel void dn_feature_scale(__global const float* feature, __global const float* variance,
                               __global float* planes, int first_plane, int4 geometry,
                               int width, int height, float kf2, float tau) {
    DnGeometry g = dn_geometry(geometry, (int2)(0, 0));
    int X = get_global_id(0), Y = get_global_id(1);
    if (X >= g.pw || Y * g.pw + X >= g.plane) return;
    int2 s = dn_source(g, width, height);
    int x = s.x, y = s.y;
    int xl = max(x - 1, 0), xr = min(x + 1, width - 1);
    int yu = max(y - 1, 0), yd = min(y + 1, height - 1);
    float3 c = vload3(y * width + x, feature);
    float3 grad2 = dn_gradient2(c, vload3(y * width + xl, feature), vload3(y * width + xr, feature)) +
                   dn_gradient2(c, vload3(yu * width + x, feature), vload3(yd * width + x, feature));
    float3 var = fmax(vload3(y * width + x, variance), 0.0f);
    float3 scale = 1.0f / (kf2 * fmax(fmax(var, grad2), (float3)(tau)));
    int i = first_plane * g.plane + Y * g.pw + X;
    planes[i] = scale.x;
    planes[i + g.plane] = scale.y;
    planes[i + 2 * g.plane] = scale.z;
}

/* The centre's contribution, weight 1: accumulators (1, U(p)) for `halves` images of 3 planes
 * each, `stride` planes apart in `img`; one work-item per accumulator pixel. */
__kernel void dn_init(__global const float* img, __global float* acc, int4 geometry, int2 accg,
                      int halves, int stride) {
    DnGeometry g = dn_geometry(geometry, accg);
    int x = get_global_id(0), y = get_global_id(1);
    int i = y * g.acc_w + x, p = dn_at(g, x, y);
    for (int h = 0; h < halves; ++h, i += 4 * g.acc_plane, p += stride * g.plane) {
        acc[i] = 1.0f;
        acc[i + g.acc_plane] = img[p];
        acc[i + 2 * g.acc_plane] = img[p + g.plane];
        acc[i + 3 * g.acc_plane] = img[p + 2 * g.plane];
    }
}

/* ---- NL-means and joint NL-means, by symmetric pairs of offsets ----
 * nlm:  w(p, q) = exp(-max(0, D(p, q) - bias) * inv_h2), D the mean over the patch and RGB of the
 *       squared differences (Buades, Coll and Morel 2005), bias = 2 sigma^2;
 * jnlm: w(p, q) = exp(-max(0, color_weight D(p, q) + normal_weight (1 - cos(n_p, n_q))
 *       + albedo_weight |A_p - A_q|^2 / 3) * inv_h2), the feature terms per pixel.
 * Both are symmetric, w(p, p + o) = w(p + o, p), so one weight image W_o serves the offsets o
 * and -o: pixel p gets W_o(p) U(p + o) and W_o(p - o) U(p - o). For each o of the half window
 * (oy > 0, or oy = 0 and ox > 0) a work-item computes W_o over the union of its tile and the
 * tile shifted by -o (rows y0 - oy to y0 + TH, the rows widened by ceil(|ox| / 8) vectors on the
 * side the shift goes) and accumulates both contributions: about 0.6 of the weights that the
 * whole window would take (measured: the joint filter 1.3x faster than one offset at a time).
 * The -o parts of the last oy + 1 union rows' weights are kept (in `history`, global memory
 * from the host, r + 1 rows per work-item and offset: private arrays that large overflowed a
 * work-group's stack), so that an output row gets both its contributions in one update of its
 * accumulators (6% faster than two updates). normal4 holds the 4-vectors of dn_pad_normal4. */
#define DP_W (DENOISE_MAX_TILE_W + 8 * DENOISE_MAX_EXTRA + 8) /* + 8: dn_box_row's odd vector */
#define DP_ROW (DP_W + 2 * DENOISE_HALO)

typedef struct DnPairArgs {
    float color_weight; /* times 1 / (3 (2f + 1)^2): D from the patch sum */
    float normal_weight;
    float albedo_weight; /* over 3: the mean over RGB */
    float inv_h2;
    float bias; /* nlm: 2 sigma^2 */
    int relative; /* the colour distance is relative (dn_channel_dist2) */
} DnPairArgs;

/* Weights of one union row: w[v] holds the patch sums of vector v on entry, the weight of
 * p0 + 8 v and p0 + 8 v + qs on return. */
inline void dn_pair_weights(__global const float* albedo, __global const float* normal4,
                            DnGeometry g, DnPairArgs a, int p0, int qs, int nv, float* w,
                            const bool joint) {
    for (int v = 0; v < nv; ++v) {
        float8 dist = a.color_weight * vload8(v, w);
        if (joint) {
            int p = p0 + 8 * v, q = p + qs, n = g.plane;
            float8 cosine = dn_load(normal4, p) * dn_load(normal4, q);
            cosine = fma(dn_load(normal4, p + n), dn_load(normal4, q + n), cosine);
            cosine = fma(dn_load(normal4, p + 2 * n), dn_load(normal4, q + 2 * n), cosine);
            cosine = fma(dn_load(normal4, p + 3 * n), dn_load(normal4, q + 3 * n), cosine);
            dist = fma(a.normal_weight, 1.0f - cosine, dist);
            dist = fma(a.albedo_weight, dn_rgb_dist2(albedo, p, qs, g.plane), dist);
        } else {
            dist -= a.bias;
        }
        vstore8(dn_weight(fmax(dist, 0.0f) * a.inv_h2), v, w);
    }
}

/* One offset o of the half window over a tile (the scheme above); d: 2 distance rows, ring: the
 * patch sums' ring, w: a union row's weights, history: the -o parts (tile_w weights at column
 * off - ox of a union row) of the last oy + 1 union rows. */
inline void dn_pair_one(__global const float* img, __global const float* albedo,
                        __global const float* normal4, __global float* acc, DnGeometry g, int2 o,
                        int f, DnPairArgs a, const bool joint, float* d, float* ring, float* w,
                        __global float* history) {
    int x0 = get_global_id(0) * g.tile_w, y0 = get_global_id(1) * g.tile_h;
    int rows = 2 * f + 1, tv = g.tile_w / 8;
    int shift = o.y * g.pw + o.x, slot = 0;
    int extra = (abs(o.x) + 7) / 8;
    int nv = tv + extra;                      /* weight vectors per union row */
    int nd = nv + 2 * DENOISE_HALO / 8;       /* distance vectors per row */
    int cx0 = x0 - (o.x > 0 ? 8 * extra : 0); /* the union's first column */
    int ry0 = y0 - o.y;                       /* and its first row */
    int last = g.tile_h + o.y + 2 * f;        /* rows of distances */
    int off = x0 - cx0;                       /* the tile's column in a union row */
    int wslot = 0;                            /* union row y's weights: (y - ry0) % (oy + 1) */
    for (int i = 0; i <= last; ++i) {
        /* distances of row i; patch sums of row i - 1, whose stores have landed (an unaligned
         * load across two fresh stores waits for them) */
        if (i < last) {
            int c = dn_at(g, cx0 - DENOISE_HALO, ry0 - f + i);
            float* row = d + (i & 1) * DP_ROW;
            for (int j = 0; j < nd; ++j)
                vstore8(dn_color_dist2(img, c + 8 * j, shift, g.plane, a.relative), j, row);
        }
        if (i == 0) continue;
        dn_box_row(d + ((i - 1) & 1) * DP_ROW, ring + slot * DP_W, nv, f);
        slot = slot + 1 == rows ? 0 : slot + 1;
        int y = ry0 + i - 1 - 2 * f; /* the union row whose patch sums are complete */
        if (y < ry0) continue;
        dn_ring_sums(ring, DP_W, rows, nv, w);
        dn_pair_weights(albedo, normal4, g, a, dn_at(g, cx0, y), shift, nv, w, joint);
        __global float* kept = history + wslot * g.tile_w;
        for (int v = 0; v < tv; ++v) vstore8(vload8(0, w + off - o.x + 8 * v), v, kept);
        wslot = wslot == o.y ? 0 : wslot + 1; /* now union row y - oy's (oy = 0: y's) */
        if (y < y0) continue;
        /* row y of the tile: W_o(p) U(p + o) from union row y, W_o(p - o) U(p - o) from union
         * row y - oy, one update of the accumulators for both */
        __global const float* w_minus = history + wslot * g.tile_w;
        const float* w_plus = w + off;
        int q = dn_at(g, x0, y), at = y * g.acc_w + x0, n = g.plane, ap = g.acc_plane;
        for (int v = 0; v < tv; ++v, q += 8, at += 8) {
            float8 wp = vload8(v, w_plus), wm = vload8(v, w_minus);
            __global float* t = acc + at;
            vstore8(vload8(0, t) + wp + wm, 0, t);
#pragma unroll
            for (int c = 1; c <= 3; ++c) {
                int qc = q + (c - 1) * n;
                float8 sum = fma(wp, dn_load(img, qc + shift), vload8(0, t + c * ap));
                vstore8(fma(wm, dn_load(img, qc - shift), sum), 0, t + c * ap);
            }
        }
    }
}

/* Two neighbouring offsets of a row of the half window, o1 = (ox, oy) and o2 = (ox + 1, oy),
 * in one pass: their union covers both, the centre's loads are shared and each output row's
 * accumulators take the four contributions in one update (measured: 1.25x the speed of one
 * offset at a time). */
inline void dn_pair_two(__global const float* img, __global const float* albedo,
                        __global const float* normal4, __global float* acc, DnGeometry g, int ox,
                        int oy, int f, DnPairArgs a, const bool joint, float* d1, float* d2,
                        float* ring1, float* ring2, float* w1, float* w2,
                        __global float* history1, __global float* history2) {
    int x0 = get_global_id(0) * g.tile_w, y0 = get_global_id(1) * g.tile_h;
    int rows = 2 * f + 1, n = g.plane, tv = g.tile_w / 8;
    int shift1 = oy * g.pw + ox, shift2 = shift1 + 1, slot = 0;
    int left = (max(ox + 1, 0) + 7) / 8, right = (max(-ox, 0) + 7) / 8; /* one is 0 */
    int nv = tv + left + right, nd = nv + 2 * DENOISE_HALO / 8;
    int cx0 = x0 - 8 * left, ry0 = y0 - oy, last = g.tile_h + oy + 2 * f, off = 8 * left;
    int wslot = 0;
    for (int i = 0; i <= last; ++i) {
        if (i < last) {
            int c = dn_at(g, cx0 - DENOISE_HALO, ry0 - f + i);
            float* row1 = d1 + (i & 1) * DP_ROW;
            float* row2 = d2 + (i & 1) * DP_ROW;
            for (int j = 0; j < nd; ++j, c += 8) {
                float8 s1 = 0.0f, s2 = 0.0f;
#pragma unroll
                for (int ch = 0; ch < 3; ++ch) {
                    float8 u = dn_load(img, c + ch * n);
                    s1 += dn_channel_dist2(u, dn_load(img, c + ch * n + shift1), a.relative);
                    s2 += dn_channel_dist2(u, dn_load(img, c + ch * n + shift2), a.relative);
                }
                vstore8(s1, j, row1);
                vstore8(s2, j, row2);
            }
        }
        if (i == 0) continue;
        dn_box_row(d1 + ((i - 1) & 1) * DP_ROW, ring1 + slot * DP_W, nv, f);
        dn_box_row(d2 + ((i - 1) & 1) * DP_ROW, ring2 + slot * DP_W, nv, f);
        slot = slot + 1 == rows ? 0 : slot + 1;
        int y = ry0 + i - 1 - 2 * f;
        if (y < ry0) continue;
        dn_ring_sums(ring1, DP_W, rows, nv, w1);
        dn_ring_sums(ring2, DP_W, rows, nv, w2);
        int p0 = dn_at(g, cx0, y);
        for (int v = 0; v < nv; ++v) {
            float8 dist1 = a.color_weight * vload8(v, w1);
            float8 dist2 = a.color_weight * vload8(v, w2);
            if (joint) {
                float8 c1 = 0.0f, c2 = 0.0f, e1 = 0.0f, e2 = 0.0f;
                int p = p0 + 8 * v, q = p + shift1;
#pragma unroll
                for (int ch = 0; ch < 4; ++ch) {
                    float8 np = dn_load(normal4, p + ch * n);
                    c1 = fma(np, dn_load(normal4, q + ch * n), c1);
                    c2 = fma(np, dn_load(normal4, q + 1 + ch * n), c2);
                }
#pragma unroll
                for (int ch = 0; ch < 3; ++ch) {
                    float8 ap = dn_load(albedo, p + ch * n);
                    float8 t1 = ap - dn_load(albedo, q + ch * n);
                    float8 t2 = ap - dn_load(albedo, q + 1 + ch * n);
                    e1 = fma(t1, t1, e1);
                    e2 = fma(t2, t2, e2);
                }
                dist1 = fma(a.albedo_weight, e1, fma(a.normal_weight, 1.0f - c1, dist1));
                dist2 = fma(a.albedo_weight, e2, fma(a.normal_weight, 1.0f - c2, dist2));
            } else {
                dist1 -= a.bias;
                dist2 -= a.bias;
            }
            vstore8(dn_weight(fmax(dist1, 0.0f) * a.inv_h2), v, w1);
            vstore8(dn_weight(fmax(dist2, 0.0f) * a.inv_h2), v, w2);
        }
        __global float* kept1 = history1 + wslot * g.tile_w;
        __global float* kept2 = history2 + wslot * g.tile_w;
        for (int v = 0; v < tv; ++v) {
            vstore8(vload8(0, w1 + off - ox + 8 * v), v, kept1);
            vstore8(vload8(0, w2 + off - ox - 1 + 8 * v), v, kept2);
        }
        wslot = wslot == oy ? 0 : wslot + 1;
        if (y < y0) continue;
        __global const float* m1 = history1 + wslot * g.tile_w;
        __global const float* m2 = history2 + wslot * g.tile_w;
        int q = dn_at(g, x0, y), at = y * g.acc_w + x0, ap = g.acc_plane;
        for (int v = 0; v < tv; ++v, q += 8, at += 8) {
            float8 wp1 = vload8(0, w1 + off + 8 * v), wp2 = vload8(0, w2 + off + 8 * v);
            float8 wm1 = vload8(v, m1), wm2 = vload8(v, m2);
            __global float* t = acc + at;
            vstore8(vload8(0, t) + ((wp1 + wp2) + (wm1 + wm2)), 0, t);
#pragma unroll
            for (int c = 1; c <= 3; ++c) {
                int qc = q + (c - 1) * n;
                float8 sum = vload8(0, t + c * ap);
                sum = fma(wp1, dn_load(img, qc + shift1), sum);
                sum = fma(wp2, dn_load(img, qc + shift2), sum);
                sum = fma(wm1, dn_load(img, qc - shift1), sum);
                vstore8(fma(wm2, dn_load(img, qc - shift2), sum), 0, t + c * ap);
            }
        }
    }
}

/* The entries of `offsets` (from the host, pyrt/denoise.py): (ox, oy, 2, 0) for the offsets
 * (ox, oy) and (ox + 1, oy), (ox, oy, 1, 0) for (ox, oy) alone. */
inline void dn_pairs_run(__global const float* img, __global const float* albedo,
                         __global const float* normal4, __global float* acc,
                         __global float* history, DnGeometry g, __global const int4* offsets,
                         int first, int count, int f, DnPairArgs a, const bool joint) {
    float d1[2 * DP_ROW], d2[2 * DP_ROW];
    float ring1[DN_RING_ROWS * DP_W], ring2[DN_RING_ROWS * DP_W];
    float w1[DP_W], w2[DP_W];
    /* this work-item's weight history: 2 x (r + 1) rows of tile_w (from the host) */
    int tile = get_global_id(1) * get_global_size(0) + get_global_id(0);
    __global float* history1 = history + tile * 2 * g.history_rows * g.tile_w;
    __global float* history2 = history1 + g.history_rows * g.tile_w;
    for (int j = 0; j < 2 * DP_ROW; ++j) d1[j] = d2[j] = 0.0f; /* an odd nv's extra vector */
    for (int k = first; k < first + count; ++k) {
        int4 e = offsets[k];
        if (e.z == 2)
            dn_pair_two(img, albedo, normal4, acc, g, e.x, e.y, f, a, joint, d1, d2, ring1, ring2,
                        w1, w2, history1, history2);
        else
            dn_pair_one(img, albedo, normal4, acc, g, e.xy, f, a, joint, d1, ring1, w1, history1);
    }
}

__kernel void dn_nlm(__global const float* img, __global float* acc, __global float* history,
                     int4 geometry, int2 accg, int4 tile, __global const int4* offsets, int first,
                     int count, int f, float inv_norm, float inv_h2, float bias, int relative) {
    DnPairArgs a = {inv_norm, 0.0f, 0.0f, inv_h2, bias, relative};
    dn_pairs_run(img, img, img, acc, history, dn_tiled(geometry, accg, tile), offsets, first,
                 count, f, a, false);
}

__kernel void dn_jnlm(__global const float* img, __global const float* albedo,
                      __global const float* normal4, __global float* acc,
                      __global float* history, int4 geometry, int2 accg, int4 tile,
                      __global const int4* offsets, int first, int count, int f, float inv_norm,
                      float inv_h2, float4 weights, int relative) {
    DnPairArgs a = {weights.x * inv_norm, weights.y, weights.z * (1.0f / 3.0f), inv_h2, 0.0f,
                    relative};
    dn_pairs_run(img, albedo, normal4, acc, history, dn_tiled(geometry, accg, tile), offsets,
                 first, count, f, a, true);
}

/* ---- Variance-aware NL-means on two half buffers ----
 * Rousselle, Knaus and Zwicker 2012 ("Adaptive rendering with non-local means filtering"), per
 * pixel and channel, Var the variance of a half buffer's mean:
 *   d2(p, q) = ((u_p - u_q)^2 - alpha (Var_p + min(Var_p, Var_q))) / (eps + k^2 (Var_p + Var_q))
 * averaged over RGB, clamped to DN_DIST_MAX, averaged over the patch. Half A is filtered with the weights of
 * half B's distances and half B with those of half A. Features after Rousselle, Manzi and
 * Zwicker 2013 ("Robust denoising using feature and color information"), per pixel:
 *   Phi2_j(p, q) = mean over RGB of ((f_p - f_q)^2 - (Var_p + min(Var_p, Var_q))) s_j(p)
 * clamped to DN_DIST_MAX, with s_j = 1 / (k_f^2 max(tau, Var_j[p], |grad_j[p]|^2)) from
 * dn_feature_scale; the feature
 * distance is the larger of albedo's and normal's, and w = min(color weight, feature weight)
 * = exp(-max(0, d2_color, d2_feature)). d2 is not symmetric in p and q, so the pairs (o, -o)
 * of nlm/jnlm do not apply; a pass takes two consecutive offsets of the host's list (all but
 * o = 0) instead (vn_pass). planes holds,
 * 3 planes each: half A, half B, the half variance, albedo, its variance, its scale s, normal,
 * its variance, its scale. */
#define VN_A 0
#define VN_B 3
#define VN_VAR 6
#define VN_ALBEDO 9
#define VN_NORMAL 18 /* a feature's variance and scale follow it: +3, +6 */
#define VN_W (DENOISE_MAX_TILE_W + 8) /* + 8: dn_box_row's odd vector */
#define VN_ROW (VN_W + 2 * DENOISE_HALO)

/* min of two finite vectors in one instruction (fmin's NaN rule costs a compare and a blend) */
inline float8 vn_min(float8 a, float8 b) { return a < b ? a : b; }

/* The feature distance of one feature (3 planes of values, then variances, then scales) for the
 * offsets at shift1 and, with `two`, shift2: the centre's values, variance and scale are loaded
 * once for both. */
inline void vn_feature(__global const float* planes, int plane, int p, int shift1, int shift2,
                       const bool two, float8* out1, float8* out2) {
    float8 s1 = 0.0f, s2 = 0.0f;
#pragma unroll
    for (int c = 0; c < 3; ++c, p += plane) {
        float8 fp = dn_load(planes, p), vp = dn_load(planes, p + 3 * plane);
        float8 sp = dn_load(planes, p + 6 * plane);
        float8 e = fp - dn_load(planes, p + shift1), vq = dn_load(planes, p + 3 * plane + shift1);
        s1 = fma(e * e - (vp + vn_min(vp, vq)), sp, s1);
        if (two) {
            e = fp - dn_load(planes, p + shift2);
            vq = dn_load(planes, p + 3 * plane + shift2);
            s2 = fma(e * e - (vp + vn_min(vp, vq)), sp, s2);
        }
    }
    *out1 = fmin(s1, 3.0f * DN_DIST_MAX) * (1.0f / 3.0f);
    *out2 = fmin(s2, 3.0f * DN_DIST_MAX) * (1.0f / 3.0f);
}

/* Both halves' colour distances of 8 pixels at c for the offset at `shift`, the centre's values
 * given: (half A, half B, half variance). */
inline void vn_color(__global const float* planes, int plane, int c, int shift, float8 ap,
                     float8 bp, float8 vp, float k2, float alpha, float eps, float8* sa,
                     float8* sb) {
    float8 vq = dn_load(planes, c + VN_VAR * plane + shift);
    float8 cancel = alpha * (vp + vn_min(vp, vq));
    float8 inv = 1.0f / (eps + k2 * (vp + vq));
    float8 ea = ap - dn_load(planes, c + shift);
    float8 eb = bp - dn_load(planes, c + VN_B * plane + shift);
    *sa = fma(ea * ea - cancel, inv, *sa);
    *sb = fma(eb * eb - cancel, inv, *sb);
}

typedef struct VnArgs {
    float k2, alpha, eps, inv_norm;
    int f;
} VnArgs;

/* One pass over the tile for the offsets o1 and, with `two`, o2 (the next offset of the host's
 * list): the centre's loads are shared, and each accumulator update takes o1's contribution and
 * then o2's, the order of one offset per pass, so the image is the same bit for bit (measured:
 * benchmarks/README.md, "vnlm's time"). Per offset m, da/db hold 2 rows of each half's distances,
 * ring_a/ring_b the last 2f + 1 rows of their horizontal patch sums, sum_a/sum_b one row of patch
 * sums, each array 2 offsets long. */
inline void vn_pass(__global const float* planes, __global float* acc, DnGeometry g, int2 o1,
                    int2 o2, const bool two, VnArgs a, float* da, float* db, float* ring_a,
                    float* ring_b, float* sum_a, float* sum_b) {
    int x0 = get_global_id(0) * g.tile_w, y0 = get_global_id(1) * g.tile_h;
    int f = a.f, rows = 2 * f + 1, last = g.tile_h + 2 * f, tv = g.tile_w / 8;
    int plane = g.plane, slot = 0, ap = g.acc_plane;
    int shift1 = o1.y * g.pw + o1.x, shift2 = two ? o2.y * g.pw + o2.x : shift1;
    const int DA = 2 * VN_ROW, RING = DN_RING_ROWS * VN_W; /* offset 2's part of each array */
    for (int i = 0; i <= last; ++i) {
        if (i < last) { /* both halves' distances of row i (patch sums: row i - 1) */
            int c0 = dn_at(g, x0 - DENOISE_HALO, y0 - a.f + i);
            int row = (i & 1) * VN_ROW;
            for (int j = 0; j < tv + 2 * DENOISE_HALO / 8; ++j) {
                float8 sa1 = 0.0f, sb1 = 0.0f, sa2 = 0.0f, sb2 = 0.0f;
                int c = c0 + 8 * j;
#pragma unroll
                for (int ch = 0; ch < 3; ++ch, c += plane) {
                    float8 ua = dn_load(planes, c), ub = dn_load(planes, c + VN_B * plane);
                    float8 vp = dn_load(planes, c + VN_VAR * plane);
                    vn_color(planes, plane, c, shift1, ua, ub, vp, a.k2, a.alpha, a.eps, &sa1,
                             &sb1);
                    if (two)
                        vn_color(planes, plane, c, shift2, ua, ub, vp, a.k2, a.alpha, a.eps,
                                 &sa2, &sb2);
                }
                /* the RGB sum (3 x the mean) clamped */
                vstore8(fmin(sa1, 3.0f * DN_DIST_MAX), j, da + row);
                vstore8(fmin(sb1, 3.0f * DN_DIST_MAX), j, db + row);
                if (two) {
                    vstore8(fmin(sa2, 3.0f * DN_DIST_MAX), j, da + DA + row);
                    vstore8(fmin(sb2, 3.0f * DN_DIST_MAX), j, db + DA + row);
                }
            }
        }
        if (i == 0) continue;
        int previous = ((i - 1) & 1) * VN_ROW;
        dn_box_row(da + previous, ring_a + slot * VN_W, tv, f);
        dn_box_row(db + previous, ring_b + slot * VN_W, tv, f);
        if (two) {
            dn_box_row(da + DA + previous, ring_a + RING + slot * VN_W, tv, f);
            dn_box_row(db + DA + previous, ring_b + RING + slot * VN_W, tv, f);
        }
        slot = slot + 1 == rows ? 0 : slot + 1;
        int y = y0 + i - 1 - 2 * f;
        if (y < y0) continue;
        dn_ring_sums(ring_a, VN_W, rows, tv, sum_a);
        dn_ring_sums(ring_b, VN_W, rows, tv, sum_b);
        if (two) {
            dn_ring_sums(ring_a + RING, VN_W, rows, tv, sum_a + VN_W);
            dn_ring_sums(ring_b + RING, VN_W, rows, tv, sum_b + VN_W);
        }
        int p = dn_at(g, x0, y), at = y * g.acc_w + x0;
        for (int v = 0; v < tv; ++v, p += 8, at += 8) {
            float8 al1, al2, no1, no2;
            vn_feature(planes + VN_ALBEDO * plane, plane, p, shift1, shift2, two, &al1, &al2);
            vn_feature(planes + VN_NORMAL * plane, plane, p, shift1, shift2, two, &no1, &no2);
            float8 feature1 = fmax(fmax(al1, no1), 0.0f), feature2 = fmax(fmax(al2, no2), 0.0f);
            /* half A with half B's weights, half B with half A's */
            float8 wa1 = dn_weight(fmax(vload8(v, sum_b) * a.inv_norm, feature1));
            float8 wb1 = dn_weight(fmax(vload8(v, sum_a) * a.inv_norm, feature1));
            float8 wa2 = 0.0f, wb2 = 0.0f;
            if (two) {
                wa2 = dn_weight(fmax(vload8(v, sum_b + VN_W) * a.inv_norm, feature2));
                wb2 = dn_weight(fmax(vload8(v, sum_a + VN_W) * a.inv_norm, feature2));
            }
            int q1 = p + shift1, q2 = p + shift2;
            __global float* ta = acc + at;
            __global float* tb = acc + 4 * ap + at;
            float8 sum = vload8(0, ta) + wa1, sumb = vload8(0, tb) + wb1;
            vstore8(two ? sum + wa2 : sum, 0, ta);
            vstore8(two ? sumb + wb2 : sumb, 0, tb);
#pragma unroll
            for (int ch = 0; ch < 3; ++ch) {
                int qa = ch * plane, qb = (VN_B + ch) * plane, t = (ch + 1) * ap;
                sum = fma(wa1, dn_load(planes, q1 + qa), vload8(0, ta + t));
                sumb = fma(wb1, dn_load(planes, q1 + qb), vload8(0, tb + t));
                if (two) {
                    sum = fma(wa2, dn_load(planes, q2 + qa), sum);
                    sumb = fma(wb2, dn_load(planes, q2 + qb), sumb);
                }
                vstore8(sum, 0, ta + t);
                vstore8(sumb, 0, tb + t);
            }
        }
    }
}

__kernel void dn_vnlm(__global const float* planes, __global float* acc, int4 geometry,
                      int2 accg, int4 tile, __global const int2* offsets, int first, int count,
                      int f, float inv_norm, float4 params) {
    DnGeometry g = dn_tiled(geometry, accg, tile);
    VnArgs a = {params.x, params.y, params.z, inv_norm, f};
    float da[2 * 2 * VN_ROW], db[2 * 2 * VN_ROW];
    float ring_a[2 * DN_RING_ROWS * VN_W], ring_b[2 * DN_RING_ROWS * VN_W];
    float sum_a[2 * VN_W], sum_b[2 * VN_W];
    for (int j = 0; j < 2 * 2 * VN_ROW; ++j) da[j] = db[j] = 0.0f; /* as in dn_pairs_run */
    int k = first, end = first + count;
    for (; k + 1 < end; k += 2)
        vn_pass(planes, acc, g, offsets[k], offsets[k + 1], true, a, da, db, ring_a, ring_b,
                sum_a, sum_b);
    if (k < end)
        vn_pass(planes, acc, g, offsets[k], offsets[k], false, a, da, db, ring_a, ring_b, sum_a,
                sum_b);
}

/* ---- Output: the weighted means, (H, W, 3) ---- */

/* halves = 1: acc / weight; halves = 2: the mean of the two halves' filtered images. */
__kernel void dn_resolve(__global const float* acc, __global float* out, int acc_w,
                         int acc_plane, int width, int height, int halves) {
    int x = get_global_id(0), y = get_global_id(1);
    if (x >= width || y >= height) return;
    int i = y * acc_w + x;
    float3 sum = (float3)(0.0f);
    for (int h = 0; h < halves; ++h, i += 4 * acc_plane) {
        float w = acc[i]; /* at least the centre's weight 1 */
        sum += (float3)(acc[i + acc_plane], acc[i + 2 * acc_plane], acc[i + 3 * acc_plane]) / w;
    }
    vstore3(sum / (float)halves, y * width + x, out);
}
