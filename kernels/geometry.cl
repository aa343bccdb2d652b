/* Ray-primitive intersection and surface interactions for spheres, quads, disks and triangles.
 * The host (pyrt/geometry.py) bakes every darts transform into world-space parameters. */

typedef struct Hit {
    float t;
    int primitive; /* < shape_count: a shape, else a triangle (index - shape_count) */
    float u, v;    /* planar (u, v) or triangle barycentrics of v1, v2 */
} Hit;

#define SKIP_MAX 4 /* the most surfaces a ray crosses at one point (more: offset past them) */
/* NO_COINCIDENT: without it, for A/B (bench_ab.py define NO_COINCIDENT) */
#if (defined(INTEGRATOR_VOLPATH) || defined(TEST_KERNELS)) && !defined(NO_COINCIDENT)
#define RAY_SKIPS /* rays that pass the boundaries they have just crossed (kernels/media.cl) */
#endif

/* Precomputed per-ray data for the watertight triangle test (Woop, Benthin, Wald 2013): the
 * axes permuted so that z is the ray's dominant axis, the shear that maps the ray onto +z, and
 * the origin in the permuted axes (vertices are then read straight into ray space). */
typedef struct RayTri {
    int kx, ky, kz;
    float sx, sy, sz;
    float ox, oy, oz;
#ifdef RAY_SKIPS
    /* primitives the ray finds no hit on while t <= skip_t: the boundaries it crossed at the
     * point it restarts just before (kernels/media.cl, "Coincident boundaries") */
    int skip_count;
    float skip_t;
    int skip[SKIP_MAX];
#endif
} RayTri;

inline float component(float3 v, int k) { return k == 0 ? v.x : (k == 1 ? v.y : v.z); }

inline RayTri ray_tri_setup(float3 origin, float3 d) {
    RayTri r;
    float3 a = fabs(d);
    r.kz = (a.x > a.y) ? (a.x > a.z ? 0 : 2) : (a.y > a.z ? 1 : 2);
    r.kx = r.kz == 2 ? 0 : r.kz + 1;
    r.ky = r.kx == 2 ? 0 : r.kx + 1;
    if (component(d, r.kz) < 0.0f) { /* keep the winding: a mirrored frame swaps x and y */
        int tmp = r.kx;
        r.kx = r.ky;
        r.ky = tmp;
    }
    float dz = component(d, r.kz);
    r.sx = component(d, r.kx) / dz;
    r.sy = component(d, r.ky) / dz;
    r.sz = 1.0f / dz;
    r.ox = component(origin, r.kx);
    r.oy = component(origin, r.ky);
    r.oz = component(origin, r.kz);
#ifdef RAY_SKIPS
    r.skip_count = 0;
#endif
    return r;
}

#ifdef RAY_SKIPS
/* Is a hit on primitive prim at t one the ray passes? */
inline bool ray_skips(const RayTri* rt, int prim, float t) {
    if (!(t <= rt->skip_t)) return false;
    for (int i = 0; i < rt->skip_count; ++i) {
        if (rt->skip[i] == prim) return true;
    }
    return false;
}
#endif

/* Sphere: t of the nearest root in (tmin, tmax). The discriminant uses the distance of the
 * centre from the ray line (Hearn-Baker form) which stays accurate for small spheres far away. */
inline bool intersect_sphere(float3 center, float radius, Ray ray, float tmin, float tmax, float* t_out) {
    float3 f = ray.origin - center;
    float b = dot(f, ray.dir);
    float3 perp = f - b * ray.dir;
    float disc = radius * radius - dot(perp, perp);
    if (disc < 0.0f) return false;
    float root = sqrt(disc);
    float c = dot(f, f) - radius * radius;
    float q = b > 0.0f ? -b - root : -b + root;
    float t0 = q != 0.0f ? c / q : 0.0f;
    float t1 = q;
    if (t0 > t1) {
        float tmp = t0;
        t0 = t1;
        t1 = tmp;
    }
    if (t0 > tmin && t0 < tmax) {
        *t_out = t0;
        return true;
    }
    if (t1 > tmin && t1 < tmax) {
        *t_out = t1;
        return true;
    }
    return false;
}

/* Quad or disk: a plane hit, then the (u, v) coordinates from the dual axes. A ray parallel to
 * the plane never hits it. */
inline bool intersect_planar(__global const Shape* s, Ray ray, float tmin, float tmax, float* t_out,
                             float* u_out, float* v_out) {
    float3 n = V3(s->normal);
    float denom = dot(n, ray.dir);
    if (denom == 0.0f) return false;
    float t = dot(V3(s->center) - ray.origin, n) / denom;
    if (!(t > tmin && t < tmax)) return false;
    float3 rel = ray.origin + t * ray.dir - V3(s->center);
    float u = dot(rel, V3(s->dual_u));
    float v = dot(rel, V3(s->dual_v));
    bool inside = s->type == SHAPE_QUAD ? (fabs(u) <= 0.5f && fabs(v) <= 0.5f) : (u * u + v * v <= 1.0f);
    if (!inside) return false;
    *t_out = t;
    *u_out = u;
    *v_out = v;
    return true;
}

inline bool intersect_shape(__global const Shape* s, Ray ray, float tmin, float tmax, float* t,
                            float* u, float* v) {
#ifdef HAS_SPHERE
    if (s->type == SHAPE_SPHERE) {
        *u = 0.0f;
        *v = 0.0f;
        return intersect_sphere(V3(s->center), s->radius, ray, tmin, tmax, t);
    }
#endif
#if defined(HAS_QUAD) || defined(HAS_DISK)
    return intersect_planar(s, ray, tmin, tmax, t, u, v);
#else
    return false;
#endif
}

/* The shear of the triangle's vertices along the ray and the three edge functions e0, e1, e2
 * (the weights of the 1st, 2nd and 3rd vertex), for one triangle (T float) or one per lane
 * (T float8); both tests below use this one arithmetic, so they agree bit for bit. */
#define TRIANGLE_EDGE_FUNCTIONS(T) \
    ax -= rt.sx * az;              \
    ay -= rt.sy * az;              \
    bx -= rt.sx * bz;              \
    by -= rt.sy * bz;              \
    cx -= rt.sx * cz;              \
    cy -= rt.sy * cz;              \
    T e0 = bx * cy - by * cx;      \
    T e1 = cx * ay - cy * ax;      \
    T e2 = ax * by - ay * bx

/* How far the t of the arithmetic above can be from the exact parameter of the triangle's
 * plane along the ray, for T float, float8 or floatb (ABS and MAX given, as 16-lane vectors
 * take no built-ins). t is a weighted sum of the corners' distances from the origin along the
 * ray, e0 az + e1 bz + e2 cz, divided by det: its absolute error is a few float ulps of those
 * distances, not of t. A ray leaving a large triangle near its plane (a bounce origin is
 * offset by 2e-6 of the hit point's coordinates, kernels/common.h offset_origin) can then find
 * that plane at a small t of the wrong sign: the floor of a 20 x 10 box, left from 3.8e-7 above
 * it at (0.19, 0, -0.1), gave t = +5.3e-7 for a plane 6.7e-7 behind the origin. First-order
 * bound in units of u = 2^-24 (a rounding of each product, difference and sum, and of the
 * translation of the corners and the shear's sx, sy): sheared x and y are off by
 * 5u (|x| + |z|) and 5u (|y| + |z|), the edge functions by err_e, and the weighted sum by
 * 3 |z| (4u |e| + err_e), over the maxima of the three corners and edge functions. Callers
 * double it: it only decides where the exact side test below runs, so erring large costs
 * time, not results, and the factor covers the terms of second order, 1 / (1 - n u), the
 * bound's own roundings, and a det whose sign the edge functions' errors could flip (t is
 * then within the bound anyway). */
#define TRIANGLE_T_ERROR(T, ABS, MAX)                                                      \
    T max_x = MAX(ABS(ax), MAX(ABS(bx), ABS(cx)));                                         \
    T max_y = MAX(ABS(ay), MAX(ABS(by), ABS(cy)));                                         \
    T max_z = MAX(ABS(az), MAX(ABS(bz), ABS(cz)));                                         \
    T max_e = MAX(ABS(e0), MAX(ABS(e1), ABS(e2)));                                         \
    T err_x = (5.0f * 0x1p-24f) * (max_x + max_z);                                         \
    T err_y = (5.0f * 0x1p-24f) * (max_y + max_z);                                         \
    T err_e = 2.0f * ((2.0f * 0x1p-24f) * max_x * max_y + err_y * max_x + err_x * max_y);  \
    T t_error = 3.0f * max_z * ((4.0f * 0x1p-24f) * max_e + err_e) * ABS(rt.sz * inv_det)

#if defined(cl_khr_fp64) || defined(__opencl_c_fp64)
#pragma OPENCL EXTENSION cl_khr_fp64 : enable
#define TRIANGLE_EXACT_SIDE
#endif

/* Is the plane of the triangle whose 9 corner coordinates are at c (coordinate `axis` of corner
 * k at c[(3 k + axis) * stride]) crossed ahead of the origin of rt's ray, t > 0? The side of
 * the origin, n . (corner - origin), and that of the direction, n . d, in double precision:
 * the differences of float coordinates are exact there (unless their magnitudes are 2^29
 * apart) and each later operation rounds to 2^-53, so the signs are right unless the origin
 * is within ~1e-15 of the corners' distances from the plane (a t of ~0 either way), where
 * the float t was off by ~1e-7 of them. It decides the hits the float test cannot place on
 * either side of the origin (t <= 2 t_error), which are rare; the rest keep the float result,
 * bit for bit. A hit ahead keeps the float t too. Without doubles on the device such hits are
 * refused, as a conservative test does (a ray from a concave corner may then pass the other
 * wall). */
inline bool triangle_ahead(__global const float* c, int stride, RayTri rt) {
#ifdef TRIANGLE_EXACT_SIDE
#pragma OPENCL FP_CONTRACT OFF
    int x = rt.kx * stride, y = rt.ky * stride, z = rt.kz * stride, next = 3 * stride;
    double ax = c[x], ay = c[y], az = c[z];
    double e1x = c[next + x] - ax, e1y = c[next + y] - ay, e1z = c[next + z] - az;
    double e2x = c[2 * next + x] - ax, e2y = c[2 * next + y] - ay, e2z = c[2 * next + z] - az;
    double nx = e1y * e2z - e1z * e2y, ny = e1z * e2x - e1x * e2z, nz = e1x * e2y - e1y * e2x;
    double side = nx * (ax - rt.ox) + ny * (ay - rt.oy) + nz * (az - rt.oz);
    /* the ray as the float test traces it, (sx, sy, 1) in the permuted axes, along +d */
    double facing = nx * rt.sx + ny * rt.sy + nz;
    if (rt.sz < 0.0f) facing = -facing;
    return side > 0.0 ? facing > 0.0 : (side < 0.0 && facing < 0.0);
#else
    return false;
#endif
}

/* Watertight ray-triangle test on vertices already relative to the ray origin, in the
 * permuted axes of rt. The edge functions of an edge shared by two triangles are computed from
 * the same two sheared vertices in both, and without contraction into fused multiply-adds
 * they are exact negatives of each other: a ray through the edge hits one triangle or both,
 * never neither, so closed meshes do not leak. Returns barycentrics of the 2nd and 3rd vertex,
 * and in `unsure` whether t is within its rounding error of 0 (then triangle_ahead decides). */
inline bool triangle_ray_space(float ax, float ay, float az, float bx, float by, float bz, float cx,
                               float cy, float cz, RayTri rt, float tmin, float tmax, float* t_out,
                               float* b1_out, float* b2_out, bool* unsure) {
#pragma OPENCL FP_CONTRACT OFF
    TRIANGLE_EDGE_FUNCTIONS(float);
    if ((e0 < 0.0f || e1 < 0.0f || e2 < 0.0f) && (e0 > 0.0f || e1 > 0.0f || e2 > 0.0f)) return false;
    float det = e0 + e1 + e2;
    if (det == 0.0f) return false; /* degenerate, or the ray lies in the triangle's plane */
    float t_scaled = rt.sz * (e0 * az + e1 * bz + e2 * cz);
    float inv_det = 1.0f / det;
    float t = t_scaled * inv_det;
    if (!(t > tmin && t < tmax)) return false;
    *t_out = t;
    *b1_out = e1 * inv_det;
    *b2_out = e2 * inv_det;
    TRIANGLE_T_ERROR(float, fabs, fmax);
    *unsure = t <= 2.0f * t_error;
    return true;
}

/* The test on a triangle's 9 corner coordinates, coordinate `axis` of corner k at
 * c[(3 k + axis) * stride]: the axis permutation is folded into the load addresses (no
 * per-component selects). */
inline bool intersect_triangle_corners(__global const float* c, int stride, RayTri rt, float tmin,
                                       float tmax, float* t_out, float* b1_out, float* b2_out) {
    int x = rt.kx * stride, y = rt.ky * stride, z = rt.kz * stride, next = 3 * stride;
    bool unsure;
    if (!triangle_ray_space(c[x] - rt.ox, c[y] - rt.oy, c[z] - rt.oz, c[next + x] - rt.ox,
                            c[next + y] - rt.oy, c[next + z] - rt.oz, c[2 * next + x] - rt.ox,
                            c[2 * next + y] - rt.oy, c[2 * next + z] - rt.oz, rt, tmin, tmax,
                            t_out, b1_out, b2_out, &unsure)) {
        return false;
    }
    return !unsure || triangle_ahead(c, stride, rt);
}

/* triangle_ray_space for 8 triangles at once, lane by lane (the same results bit for bit; the
 * caller runs triangle_ahead on the lanes set in `unsure`). */
inline float8 triangle_ray_space8(float8 ax, float8 ay, float8 az, float8 bx, float8 by,
                                  float8 bz, float8 cx, float8 cy, float8 cz, RayTri rt,
                                  float tmin, float tmax, float8* b1_out, float8* b2_out,
                                  int8* unsure) {
#pragma OPENCL FP_CONTRACT OFF
    TRIANGLE_EDGE_FUNCTIONS(float8);
    int8 outside = ((e0 < 0.0f) | (e1 < 0.0f) | (e2 < 0.0f)) & ((e0 > 0.0f) | (e1 > 0.0f) | (e2 > 0.0f));
    float8 det = e0 + e1 + e2;
    float8 inv_det = 1.0f / det;
    float8 t = (rt.sz * (e0 * az + e1 * bz + e2 * cz)) * inv_det;
    int8 ok = ~outside & (det != 0.0f) & (t > tmin) & (t < tmax);
    *b1_out = e1 * inv_det;
    *b2_out = e2 * inv_det;
    *unsure = (int8)(0);
    if (any(ok)) { /* mostly not: most blocks a ray tests it misses */
        TRIANGLE_T_ERROR(float8, fabs, fmax);
        *unsure = ok & (t <= 2.0f * t_error);
    }
    return select((float8)(INF_F), t, ok);
}

/* What the integrator needs to know about a hit point. */
typedef struct Surface {
    float3 p;
    float3 ng; /* geometric normal, the primitive's own orientation (front side) */
    float3 ns; /* shading normal, on the same side as ng */
    int material;
    int light;
#if defined(HAS_ANISOTROPY) || defined(HAS_NORMAL_MAPS)
    float3 dpdu; /* tangent for anisotropic BSDFs: dP/du, or a fallback (kernels/scene.cl) */
#endif
#ifdef HAS_NORMAL_MAPS
    float3 dpdv;     /* with dpdu, the tangents of normal and bump maps (kernels/scene.cl) */
    int uv_tangents; /* dpdu, dpdv are the derivatives of sf.uv (a mesh with uvs) */
#endif
#ifdef HAS_TEXTURES
    float2 uv;   /* the triangle's interpolated uvs ((0, 0) without); shapes: kernels/textures.cl */
    int space;   /* the primitive's object space (pyrt/textures.py texture_spaces); -1: none */
    float3 wo;   /* toward the viewer (-ray.dir), for the fresnel and facing textures */
#endif
#if defined(HAS_TEX_WIREFRAME) || defined(HAS_TEX_VERTEX_COLOR)
    int primitive; /* the hit's (Hit.primitive), for the wireframe texture; -1: none */
#endif
#ifdef HAS_TEX_LIGHT_PATH
    int path_depth; /* bounces before the ray that found the point (the light path texture) */
    int evaluation; /* who evaluates the point's textures: LP_EVAL_*, below */
    int ray_kind;     /* the bounce that made the ray: RAY_* bits, below */
    float ray_length; /* from the ray's start (its vertex, or the transparent surface passed) */
    uint path_counts; /* the path's bounces by kind (COUNT_*, below) */
#endif
} Surface;

#ifdef HAS_TEX_LIGHT_PATH
/* Who evaluates the textures at a point, as the light path texture sees it (Cycles' path
 * flags): a ray that found it (the path's flags), a shadow ray passing it (PATH_RAY_SHADOW
 * alone), light sampling at the point it picked on an emitter (PATH_RAY_EMISSION alone), the
 * background seen by an escaping ray (the path's flags and PATH_RAY_EMISSION). Cycles' ray
 * depth is one more than the path's bounces for the last three. */
#define LP_EVAL_HIT 0
#define LP_EVAL_SHADOW 1
#define LP_EVAL_LIGHT_SAMPLE 2
#define LP_EVAL_BACKGROUND 3

/* The kinds of a ray as Cycles' path flags name them (the Light Path node's "is ... ray"
 * outputs): the bounce that made it (kernels/path.cl bounce_ray_kind); a camera ray, a shadow
 * ray and next-event estimation's evaluation of an emitter have none. */
#define RAY_KIND(mode) (1 << ((mode) - TEX_LIGHT_PATH_DIFFUSE))
#define RAY_DIFFUSE RAY_KIND(TEX_LIGHT_PATH_DIFFUSE)
#define RAY_GLOSSY RAY_KIND(TEX_LIGHT_PATH_GLOSSY)
#define RAY_SINGULAR RAY_KIND(TEX_LIGHT_PATH_SINGULAR)
#define RAY_REFLECT RAY_KIND(TEX_LIGHT_PATH_REFLECT)
#define RAY_TRANSMIT RAY_KIND(TEX_LIGHT_PATH_TRANSMIT)
#define RAY_VOLUME_SCATTER RAY_KIND(TEX_LIGHT_PATH_VOLUME)
#endif

/* The path's bounces by kind, as Cycles counts them (its diffuse, glossy, transmission and
 * transparent bounces: a reflection is diffuse or glossy by its lobe, every transmission a
 * transmission, a transparent surface passed transparent), one byte each in a uint
 * (saturating at 255), at bit COUNT_* (the light path texture's DEPTH modes in order). */
#define COUNT_DIFFUSE 0
#define COUNT_GLOSSY 8
#define COUNT_TRANSMISSION 16
#define COUNT_TRANSPARENT 24
inline uint count_add(uint counts, int shift) {
    return ((counts >> shift) & 255u) < 255u ? counts + (1u << shift) : counts;
}

#if defined(HAS_ANISOTROPY) || defined(HAS_NORMAL_MAPS)
/* dP/du of a triangle from its edges e1, e2 and their uv differences d1, d2; where the uvs
 * span no area, the fallback. Only the direction matters (the frame normalizes it). */
inline float3 triangle_dpdu(float3 e1, float3 e2, float2 d1, float2 d2, float3 fallback) {
    float det = d1.x * d2.y - d1.y * d2.x;
    if (det == 0.0f) return fallback;
    return (det > 0.0f ? 1.0f : -1.0f) * (d2.y * e1 - d1.y * e2);
}
#endif
