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

/* Points: out = warp(u), 2 floats per sample. */
__kernel void warp_points(int warp, int count, __global const float2* u, __global float2* out) {
    int i = get_global_id(0);
    if (i >= count) return;
    float2 p = (float2)(NAN);
    switch (warp) {
    case WARP_CONCENTRIC_DISK: p = sample_concentric_disk(u[i]); break;
    case WARP_UNIFORM_TRIANGLE: p = sample_uniform_triangle(u[i]); break;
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
