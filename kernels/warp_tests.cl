/* For tests (tests/test_sampling.py): the sampling warps of common.h applied to a batch of
 * unit-square points, and their pdfs evaluated on a batch of directions. */

#ifdef TEST_KERNELS /* tests/harness.py builds these; renders leave them out */

#define WARP_COSINE_HEMISPHERE 0
#define WARP_UNIFORM_CONE 1 /* param: 1 - cos(half-angle) */
#define WARP_UNIFORM_SPHERE 2
#define WARP_COSINE_POWER 3 /* param: exponent */

/* Directions: out = warp(u), 3 floats per sample. */
__kernel void warp_directions(int warp, float param, int count, __global const float2* u,
                              __global float* out) {
    int i = get_global_id(0);
    if (i >= count) return;
    float2 s = u[i];
    float3 d = (float3)(0.0f);
    switch (warp) {
    case WARP_COSINE_HEMISPHERE: d = sample_cosine_hemisphere(s); break;
    case WARP_UNIFORM_CONE: d = sample_uniform_cone(s, param); break;
    case WARP_UNIFORM_SPHERE: d = sample_uniform_sphere(s); break;
    case WARP_COSINE_POWER: d = sample_cosine_power(s, param); break;
    default: d = (float3)(NAN); break;
    }
    vstore3(d, i, out);
}

/* The pdf common.h gives each direction warp, on directions (3 floats each); the uniform
 * sphere has no pdf function in common.h, so it is left out. */
__kernel void warp_pdfs(int warp, float param, int count, __global const float* dirs,
                        __global float* out) {
    int i = get_global_id(0);
    if (i >= count) return;
    float3 d = vload3(i, dirs);
    float pdf = NAN;
    switch (warp) {
    case WARP_COSINE_HEMISPHERE: pdf = cosine_hemisphere_pdf(d.z); break;
    case WARP_UNIFORM_CONE: pdf = d.z >= 1.0f - param ? uniform_cone_pdf(param) : 0.0f; break;
    case WARP_COSINE_POWER: pdf = cosine_power_pdf(d.z, param); break;
    default: break;
    }
    out[i] = pdf;
}

#define WARP_CONCENTRIC_DISK 0
#define WARP_UNIFORM_TRIANGLE 1 /* barycentrics (b1, b2) */
#define WARP_COS_SIN_TURN 2     /* (cos, sin) of 2 pi u.x */
#define WARP_ATAN2_POLY 3       /* (atan2_poly(u.y, u.x), 0) */

/* Points: out = warp(u), 2 floats per sample. */
__kernel void warp_points(int warp, int count, __global const float2* u, __global float2* out) {
    int i = get_global_id(0);
    if (i >= count) return;
    float2 p = (float2)(NAN);
    switch (warp) {
    case WARP_CONCENTRIC_DISK: p = sample_concentric_disk(u[i]); break;
    case WARP_UNIFORM_TRIANGLE: p = sample_uniform_triangle(u[i]); break;
    case WARP_COS_SIN_TURN: p = cos_sin_turn(u[i].x); break;
    case WARP_ATAN2_POLY: p = (float2)(atan2_poly(u[i].y, u[i].x), 0.0f); break;
    default: break;
    }
    out[i] = p;
}

/* one_minus_cos_from_sin2 on a batch of sin^2 values. */
__kernel void warp_one_minus_cos(int count, __global const float* sin2, __global float* out) {
    int i = get_global_id(0);
    if (i >= count) return;
    out[i] = one_minus_cos_from_sin2(sin2[i]);
}

#endif

/* ---- Participating media (tests/test_media.py) ---- */

#ifdef TEST_KERNELS
/* hg_sample about dir (3 floats) on a batch of unit-square points: directions (3 floats
 * each) and the pdfs hg_sample returns. */
__kernel void hg_sample_batch(float g, __global const float* dir, int count,
                              __global const float2* u, __global float* out,
                              __global float* pdf_out) {
    int i = get_global_id(0);
    if (i >= count) return;
    float pdf = NAN;
    float3 w = hg_sample(g, vload3(0, dir), u[i], &pdf);
    vstore3(w, i, out);
    pdf_out[i] = pdf;
}

/* hg_pdf(g, dir, wi) on a batch of directions wi (3 floats each). */
__kernel void hg_pdf_batch(float g, __global const float* dir, int count,
                           __global const float* wi, __global float* out) {
    int i = get_global_id(0);
    if (i >= count) return;
    out[i] = hg_pdf(g, vload3(0, dir), vload3(i, wi));
}
#endif

#if defined(TEST_KERNELS) && defined(HAS_MEDIA)
/* One free flight per work item (sample_medium) through media[index] up to t_max, with its
 * own random numbers (pixel i, sample 0, seed) and beta = r_u = r_l = 1 at the start: the
 * event, its distance (NAN unless it scattered), and beta, r_u, r_l after it (3 floats each). */
__kernel void medium_flights(__global const Medium* media, int index, float t_max, int hero,
                             uint seed, int count, __global int* event, __global float* t_out,
                             __global float* beta_out, __global float* r_u_out,
                             __global float* r_l_out) {
    int i = get_global_id(0);
    if (i >= count) return;
    Rng rng = rng_make((uint)i, 0u, seed);
    float3 beta = (float3)(1.0f), r_u = (float3)(1.0f), r_l = (float3)(1.0f);
    float t = NAN;
    event[i] = sample_medium(&media[index], t_max, hero, &rng, &beta, &r_u, &r_l, &t);
    t_out[i] = t;
    vstore3(beta, i, beta_out);
    vstore3(r_u, i, r_u_out);
    vstore3(r_l, i, r_l_out);
}

/* segment_transmittance of media[index] over d[i], one estimate per work item (pixel i,
 * sample 0, seed), starting from tr = r_u = r_l = 1 (3 floats each out). */
__kernel void medium_segments(__global const Medium* media, int index, int hero, uint seed,
                              int count, __global const float* d, __global float* tr_out,
                              __global float* r_u_out, __global float* r_l_out) {
    int i = get_global_id(0);
    if (i >= count) return;
    Rng rng = rng_make((uint)i, 0u, seed);
    float3 tr = (float3)(1.0f), r_u = (float3)(1.0f), r_l = (float3)(1.0f);
    segment_transmittance(&media[index], d[i], hero, &rng, &tr, &r_u, &r_l);
    vstore3(tr, i, tr_out);
    vstore3(r_u, i, r_u_out);
    vstore3(r_l, i, r_l_out);
}

/* shadow_transmittance through the scene for a batch of rays (origins, unit dirs, 3 floats
 * each) over dist[i], starting in the world medium `world` and inside the closed surfaces of
 * materials inside[2 i] and then inside[2 i + 1] (-1: none; materials with interior media,
 * entered as a ray entering them would), with random numbers (pixel i, sample 0, seed). */
__kernel void shadow_rays(SCENE_ARGS, int world, int hero, uint seed, int count,
                          __global const float* origins, __global const float* dirs,
                          __global const float* dist, __global const int* inside,
                          __global float* tr_out, __global float* r_u_out,
                          __global float* r_l_out) {
    int i = get_global_id(0);
    if (i >= count) return;
    SCENE_INIT;
    Rng rng = rng_make((uint)i, 0u, seed);
    MediumStack stack = medium_stack(world);
    for (int k = 0; k < 2; ++k) {
        int material = inside[2 * i + k];
        if (material >= 0) {
            cross_boundary(&scene, &stack, material, (float3)(0.0f, 0.0f, 1.0f),
                           (float3)(0.0f, 0.0f, -1.0f));
        }
    }
    Ray ray = {vload3(i, origins), vload3(i, dirs)};
    float3 r_u = (float3)(1.0f), r_l = (float3)(1.0f);
    float3 tr = shadow_transmittance(&scene, ray, dist[i], 0.0f, stack, hero, 0, 0u, &rng, &r_u,
                                     &r_l);
    vstore3(tr, i, tr_out);
    vstore3(r_u, i, r_u_out);
    vstore3(r_l, i, r_l_out);
}
#endif

/* ---- Microfacet distributions (tests/test_microfacet.py) ---- */

#ifdef TEST_KERNELS
/* beckmann_visible_slope_x for a batch of incidences (cos theta, sin theta) of the alpha = 1
 * configuration (2 floats each) and uniforms u. */
__kernel void beckmann_slopes(int count, __global const float* cs, __global const float* u,
                              __global float* out) {
    int i = get_global_id(0);
    if (i >= count) return;
    float c = cs[2 * i], s = cs[2 * i + 1];
    float a = c / s;
    out[i] = beckmann_visible_slope_x(c, s, a, exp(-a * a), beckmann_erfcx(a), u[i]);
}

/* erfc(z) as kernels/microfacet.h takes it, e^{-z^2} beckmann_erfcx(z), for z >= 0. */
__kernel void beckmann_erfc(int count, __global const float* z, __global float* out) {
    int i = get_global_id(0);
    if (i >= count) return;
    out[i] = exp(-z[i] * z[i]) * beckmann_erfcx(z[i]);
}

/* L(w) = microfacet_projected_roughness of a batch of directions (3 floats each). */
__kernel void projected_roughness_batch(int distribution, float alpha_u, float alpha_v,
                                        int count, __global const float* w,
                                        __global float* out) {
    int i = get_global_id(0);
    if (i >= count) return;
    out[i] = microfacet_projected_roughness(vload3(i, w), (float2)(alpha_u, alpha_v),
                                            distribution);
}

/* microfacet_sample_visible_normal for one wo (3 floats) and a batch of uniforms: the
 * normals (3 floats each) and the L(wo) that the sampler returns with each. */
__kernel void visible_normals(int distribution, float alpha_u, float alpha_v,
                              __global const float* wo, int count, __global const float2* u,
                              __global float* h_out, __global float* l_out) {
    int i = get_global_id(0);
    if (i >= count) return;
    float l;
    float3 h = microfacet_sample_visible_normal(vload3(0, wo), (float2)(alpha_u, alpha_v), u[i],
                                                distribution, &l);
    vstore3(h, i, h_out);
    l_out[i] = l;
}
#endif
