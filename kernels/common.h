/* Common math shared by every kernel file. The struct layouts and enumerations are generated
 * from pyrt/layout.py and put in front of this header by pyrt/program.py. */

#define PI 3.14159265358979323846f
#define INV_PI 0.31830988618379067154f
#define INV_TWO_PI 0.15915494309189533577f
#define INF_F INFINITY
#define ONE_MINUS_EPSILON 0x1.fffffep-1f
/* relMSE's epsilon: the error of a pixel is (x - y)^2 / (y^2 + RELATIVE_EPSILON) (pyrt/metrics.py);
 * the adaptive sampler's estimator and the error records use the same one. */
#define RELATIVE_EPSILON 0.01f

#define V3(a) ((float3)((a)[0], (a)[1], (a)[2]))

/* A hint that the cache line at p is read soon, so that several misses overlap: a prefetch
 * instruction where the compiler has one (PoCL; OpenCL's own prefetch() is a no-op there). */
#if defined(__has_builtin)
#if __has_builtin(__builtin_prefetch)
#define PREFETCH(p) __builtin_prefetch(p)
#endif
#endif
#ifndef PREFETCH
#define PREFETCH(p) ((void)0)
#endif

/* floor(x) of a float by the compiler's builtin where it has one: a rounding instruction
 * (x86: roundss), where PoCL's library floor() is a branchy software sequence; the same
 * value (floor is exact). */
#if defined(__has_builtin)
#if __has_builtin(__builtin_floorf)
#define FLOORF(x) __builtin_floorf(x)
#endif
#endif
#ifndef FLOORF
#define FLOORF(x) floor(x)
#endif

typedef struct Ray {
    float3 origin;
    float3 dir; /* unit length */
} Ray;

#if defined(RAY_BUNDLES) || defined(PACKET_PATHS)
/* Vector lanes, one sample per lane: bundles (BUNDLE_RAYS samples of a pixel at a time,
 * kernels/bundle.cl traces their rays; pyrt/program.py bundle_rays picks 16 where the device
 * has 16-lane vectors) or packets (one sample of PACKET_LANES pixels, kernels/packet.cl).
 * kernels/rng.cl draws their random numbers and kernels/camera.cl makes their camera rays. */
#ifdef RAY_BUNDLES
#ifndef BUNDLE_RAYS
#define BUNDLE_RAYS 8
#endif
#define LANES BUNDLE_RAYS
#else
#define LANES PACKET_LANES
#endif
inline float max_of_8(float8 a) {
    float4 h = fmax(a.lo, a.hi);
    float2 q = fmax(h.lo, h.hi);
    return fmax(q.x, q.y);
}
#if LANES == 8
typedef float8 floatb;
typedef int8 intb;
typedef uint8 uintb;
#define LANE_BITS (int8)(1, 2, 4, 8, 16, 32, 64, 128)
#define LANE_INDEX (uint8)(0, 1, 2, 3, 4, 5, 6, 7)
#define vloadb vload8
#define vloadb_int vload8
#define vstoreb vstore8
#define convert_floatb convert_float8
#define sqrt_lanes sqrt
#define lane_maskb(m) lane_mask8(m)
#define as_floatb as_float8
#define as_intb as_int8
#define as_uintb as_uint8
#define bundle_max max_of_8
#elif LANES == 16
typedef float16 floatb;
typedef int16 intb;
typedef uint16 uintb;
#define LANE_BITS \
    (int16)(1, 2, 4, 8, 16, 32, 64, 128, 256, 512, 1024, 2048, 4096, 8192, 16384, 32768)
#define LANE_INDEX (uint16)(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15)
/* pyrt/program.py compiles these functions for the AVX-512 CPU of PoCL's built-in library,
 * whose declarations lack that target, so no 16-lane vector goes to or from a built-in: loads
 * and stores by halves, select, fabs, signbit and nextafter by operators. */
#define vloadb(o, p) ((float16)(vload8(2 * (o), p), vload8(2 * (o) + 1, p)))
#define vloadb_int(o, p) ((int16)(vload8(2 * (o), p), vload8(2 * (o) + 1, p)))
#define vstoreb(v, o, p)                \
    do {                                \
        vstore8((v).lo, 2 * (o), (p));     \
        vstore8((v).hi, 2 * (o) + 1, (p)); \
    } while (0)
#define convert_floatb(v) ((float16)(convert_float8((v).lo), convert_float8((v).hi)))
#define sqrt_lanes(v) ((float16)(sqrt((v).lo), sqrt((v).hi)))
#define lane_maskb(m) (lane_mask8((m).lo) | (lane_mask8((m).hi) << 8))
#define as_floatb as_float16
#define as_intb as_int16
#define as_uintb as_uint16
inline float bundle_max(float16 a) { return max_of_8(fmax(a.lo, a.hi)); }
#else
#error "the lanes (BUNDLE_RAYS or PACKET_LANES) must be 8 or 16"
#endif
#define abs_lanes(x) as_floatb(as_intb(x) & 0x7fffffff) /* fabs, lane by lane */
#endif /* RAY_BUNDLES || PACKET_PATHS */

inline float max_component(float3 v) { return fmax(v.x, fmax(v.y, v.z)); }
inline float max_abs_component(float3 v) { return max_component(fabs(v)); }
inline float luminance(float3 c) { return 0.2126f * c.x + 0.7152f * c.y + 0.0722f * c.z; }
inline float sqr(float x) { return x * x; }
inline float safe_sqrt(float x) { return sqrt(fmax(x, 0.0f)); }
inline float safe_acos(float x) { return acos(clamp(x, -1.0f, 1.0f)); }
inline float clamp_cos(float x) { return clamp(x, -1.0f, 1.0f); }
inline bool is_black(float3 c) { return c.x <= 0.0f && c.y <= 0.0f && c.z <= 0.0f; }
inline bool all_finite(float3 c) { return isfinite(c.x) && isfinite(c.y) && isfinite(c.z); }

/* Ask for the cache lines of `bytes` bytes at p ahead of their use. PoCL's CPU device compiles
 * for the host, whose address spaces are all one: there the compiler's prefetch instruction
 * (OpenCL's prefetch() is a no-op in PoCL); elsewhere OpenCL's, a hint a driver may ignore. */
inline void prefetch_bytes(__global const void* p, int bytes) {
    __global const char* c = (__global const char*)p;
#if defined(__x86_64__) || defined(__aarch64__)
    for (int i = 0; i < bytes; i += 64) __builtin_prefetch((const void*)(size_t)(c + i));
#else
    prefetch(c, (size_t)bytes);
#endif
}

/* A unit vector from 32 bits: two snorm16 coordinates of the octahedral map (Meyer et al. 2010;
 * pyrt/flatten.py octahedral_encode), x in the low half. The octahedron |x| + |y| + |z| = 1
 * is unfolded onto the square: its lower half (z < 0) onto the corners beyond the diagonals. */
inline float3 octahedral_decode(uint word) {
    float x = (float)(short)(word & 0xFFFFu) * (1.0f / 32767.0f);
    float y = (float)(short)(word >> 16) * (1.0f / 32767.0f);
    float z = 1.0f - fabs(x) - fabs(y);
    if (z < 0.0f) {
        float fx = (1.0f - fabs(y)) * (x >= 0.0f ? 1.0f : -1.0f);
        y = (1.0f - fabs(x)) * (y >= 0.0f ? 1.0f : -1.0f);
        x = fx;
    }
    return normalize((float3)(x, y, z));
}

/* An orthonormal basis around a unit vector n (Duff et al. 2017, branchless, no singularity). */
inline void make_frame(float3 n, float3* t, float3* b) {
    float sign = n.z >= 0.0f ? 1.0f : -1.0f;
    float a = -1.0f / (sign + n.z);
    float c = n.x * n.y * a;
    *t = (float3)(1.0f + sign * n.x * n.x * a, sign * c, -sign * n.x);
    *b = (float3)(c, sign + n.y * n.y * a, -n.y);
}

typedef struct Frame {
    float3 t, b, n;
} Frame;

inline Frame frame_from_normal(float3 n) {
    Frame f;
    f.n = n;
    make_frame(n, &f.t, &f.b);
    return f;
}
/* A basis around n whose first axis is the tangent t made orthogonal to n (Gram-Schmidt), so
 * anisotropic BSDFs line up with a surface's parameterization; where t is zero or parallel to
 * n, the frame of frame_from_normal. */
inline Frame frame_from_normal_tangent(float3 n, float3 t) {
    float3 tp = t - dot(t, n) * n;
    float len2 = dot(tp, tp);
    if (!(len2 > 1e-12f * dot(t, t))) return frame_from_normal(n);
    Frame f;
    f.n = n;
    f.t = tp * rsqrt(len2);
    f.b = cross(n, f.t);
    return f;
}

inline float3 to_local(Frame f, float3 v) { return (float3)(dot(v, f.t), dot(v, f.b), dot(v, f.n)); }
inline float3 to_world(Frame f, float3 v) { return v.x * f.t + v.y * f.b + v.z * f.n; }

inline float3 reflect_about(float3 w, float3 n) { return 2.0f * dot(w, n) * n - w; }

/* Spawn a ray from a surface point: push the origin off the surface along the geometric
 * normal, to the side the new direction leaves on, by an amount that scales with the magnitude
 * of the point's coordinates (float error in p is relative to |p|), so tiny and huge scenes
 * both avoid self-intersection. */
inline float offset_distance(float3 p) { return 2e-6f * fmax(max_abs_component(p), 1e-4f); }

inline float3 offset_origin(float3 p, float3 geometric_normal, float3 dir) {
    float eps = offset_distance(p);
    return p + (dot(dir, geometric_normal) >= 0.0f ? eps : -eps) * geometric_normal;
}

/* Multiple importance sampling weights for strategy a against strategy b: the power
 * heuristic, of exponent 2 unless MIS_BALANCE (exponent 1) or MIS_POWER (any other). */
inline float mis_weight(float pdf_a, float pdf_b) {
#ifdef MIS_BALANCE
    return pdf_a / fmax(pdf_a + pdf_b, 1e-30f);
#elif defined(MIS_POWER)
    if (!(pdf_a > 0.0f)) return 0.0f;
    return 1.0f / (1.0f + pow(pdf_b / pdf_a, MIS_POWER)); /* a^p / (a^p + b^p), no overflow */
#else
    float a2 = pdf_a * pdf_a, b2 = pdf_b * pdf_b;
    if (isinf(a2)) return 1.0f;
    return a2 / fmax(a2 + b2, 1e-30f);
#endif
}

/* ---- Warping functions: unit square to common domains ---- */

/* (cos t, sin t) for |t| <= pi/4: Taylor series to t^10 and t^9 are within 1 ulp there and
 * need no argument reduction (PoCL's cos and sin reduce every argument, which cost about 10%
 * of a diffuse path in sample_concentric_disk). */
inline float2 cos_sin_quarter(float t) {
    float t2 = t * t;
    float s = 1.0f / 362880.0f;
    s = s * t2 - 1.0f / 5040.0f;
    s = s * t2 + 1.0f / 120.0f;
    s = s * t2 - 1.0f / 6.0f;
    s = s * t2 + 1.0f;
    float c = -1.0f / 3628800.0f;
    c = c * t2 + 1.0f / 40320.0f;
    c = c * t2 - 1.0f / 720.0f;
    c = c * t2 + 1.0f / 24.0f;
    c = c * t2 - 0.5f;
    c = c * t2 + 1.0f;
    return (float2)(c, s * t);
}

/* atan2(y, x) in [-pi, pi] from a polynomial for atan on [0, 1] (a least-squares fit in a^2
 * of degree 8, reweighted towards the smallest largest error) and the octant's symmetries:
 * within 2.3 ulp of atan2 (measured on 5M directions; PoCL's is within 1), where PoCL's took
 * 40 ns, a tenth of an envmap render. (0, 0) gives 0. */
#define ATAN_UNIT_POLY(a, s)                                                                  \
    ((a) * (1.0f + (s) * (-0.3333309292793274f + (s) * (0.19993054866790771f + (s) *          \
    (-0.14207133650779724f + (s) * (0.1065467819571495f + (s) * (-0.07533678412437439f +      \
    (s) * (0.04303939640522003f + (s) * (-0.016283027827739716f +                             \
    (s) * 0.002903557848185301f)))))))))
inline float atan2_poly(float y, float x) {
    float ax = fabs(x), ay = fabs(y);
    float a = fmin(ax, ay) / fmax(fmax(ax, ay), 1e-37f), s = a * a;
    float r = ATAN_UNIT_POLY(a, s);
    if (ay > ax) r = 0.5f * PI - r;
    if (x < 0.0f) r = PI - r;
    return y < 0.0f ? -r : r;
}

/* (cos, sin) of the angle 2 pi u for u in [0, 1]: the nearest quarter turn k and the rest
 * t = 2 pi u - k pi / 2, |t| <= pi / 4 (4 u - k is exact), then (cos t, sin t) turned by k
 * quarter turns, which only swaps and negates. The azimuth of every sampled direction:
 * PoCL's cos and sin of it spent a fifth of their time in argument reduction. */
inline float2 cos_sin_turn(float u) {
    float k = rint(4.0f * u);
    float2 cs = cos_sin_quarter((PI / 2.0f) * (4.0f * u - k));
    int quarter = (int)k & 3;
    float2 turned = quarter & 1 ? (float2)(-cs.y, cs.x) : cs;
    return quarter & 2 ? -turned : turned;
}

inline float2 sample_concentric_disk(float2 u) {
    float2 o = 2.0f * u - (float2)(1.0f, 1.0f);
    if (o.x == 0.0f && o.y == 0.0f) return (float2)(0.0f, 0.0f);
    /* the angle is t (x-major) or pi/2 - t (y-major: cos and sin swap), t in [-pi/4, pi/4] */
    bool x_major = fabs(o.x) > fabs(o.y);
    float r = x_major ? o.x : o.y;
    float2 cs = cos_sin_quarter((PI / 4.0f) * (x_major ? o.y / o.x : o.x / o.y));
    return r * (x_major ? cs : cs.yx);
}

inline float3 sample_cosine_hemisphere(float2 u) {
    float2 d = sample_concentric_disk(u);
    float z = safe_sqrt(1.0f - d.x * d.x - d.y * d.y);
    return (float3)(d.x, d.y, z);
}
inline float cosine_hemisphere_pdf(float cos_theta) { return fmax(cos_theta, 0.0f) * INV_PI; }

/* Uniform direction in a cone around +z, given 1 - cos(half-angle): passing that difference
 * instead of the cosine keeps tiny cones (a sun of 1e-4 degrees) exact in float. */
inline float3 sample_uniform_cone(float2 u, float one_minus_cos_max) {
    float x = u.x * one_minus_cos_max; /* 1 - cos(theta) */
    float cos_theta = 1.0f - x;
    float sin_theta = safe_sqrt(x * (2.0f - x));
    float2 cs = cos_sin_turn(u.y);
    return (float3)(cs.x * sin_theta, cs.y * sin_theta, cos_theta);
}
inline float uniform_cone_pdf(float one_minus_cos_max) {
    return 1.0f / (2.0f * PI * fmax(one_minus_cos_max, 1e-35f));
}

/* 1 - sqrt(1 - s2) without cancellation, for s2 = sin^2 of a cone's half-angle. */
inline float one_minus_cos_from_sin2(float s2) { return s2 / (1.0f + safe_sqrt(1.0f - s2)); }

inline float3 sample_uniform_sphere(float2 u) {
    float z = 1.0f - 2.0f * u.x;
    float r = safe_sqrt(1.0f - z * z);
    float2 cs = cos_sin_turn(u.y);
    return (float3)(r * cs.x, r * cs.y, z);
}

/* Uniform barycentrics on a triangle (the square-root parameterization). */
inline float2 sample_uniform_triangle(float2 u) {
    float s = sqrt(u.x);
    return (float2)(1.0f - s, u.y * s);
}

/* Cosine-power lobe around +z: pdf (n + 1) / (2 pi) cos^n(theta). */
inline float3 sample_cosine_power(float2 u, float exponent) {
    float cos_theta = pow(u.x, 1.0f / (exponent + 1.0f));
    float sin_theta = safe_sqrt(1.0f - cos_theta * cos_theta);
    float2 cs = cos_sin_turn(u.y);
    return (float3)(cs.x * sin_theta, cs.y * sin_theta, cos_theta);
}
inline float cosine_power_pdf(float cos_theta, float exponent) {
    return cos_theta > 0.0f ? (exponent + 1.0f) * INV_TWO_PI * pow(cos_theta, exponent) : 0.0f;
}
