/* Counter-based random numbers: every value is a hash of (pixel, sample index, dimension,
 * seed), so a sample's random numbers do not depend on which pass or thread computed it.
 * The hash is pcg4d (Jarzynski and Olano, "Hash Functions for GPU Rendering", JCGT 2020). */

typedef struct Rng {
    uint pixel, sample, dimension, seed;
} Rng;

/* pcg4d's rounds on its four words x, y, z, w: uints, or vectors of one word per lane. */
#define PCG4D(x, y, z, w)          \
    do {                           \
        x = x * 1664525u + 1013904223u; \
        y = y * 1664525u + 1013904223u; \
        z = z * 1664525u + 1013904223u; \
        w = w * 1664525u + 1013904223u; \
        x += y * w;                \
        y += z * x;                \
        z += x * y;                \
        w += y * z;                \
        x ^= x >> 16u;             \
        y ^= y >> 16u;             \
        z ^= z >> 16u;             \
        w ^= w >> 16u;             \
        x += y * w;                \
        y += z * x;                \
        z += x * y;                \
        w += y * z;                \
    } while (0)

inline uint4 pcg4d(uint4 v) {
    uint x = v.x, y = v.y, z = v.z, w = v.w;
    PCG4D(x, y, z, w);
    return (uint4)(x, y, z, w);
}

inline Rng rng_make(uint pixel, uint sample, uint seed) {
    Rng r = {pixel, sample, 0u, seed};
    return r;
}

/* Four independent uniforms in [0, 1), 24 bits each; each call consumes one dimension. */
inline float4 rng_next4(Rng* r) {
    uint4 h = pcg4d((uint4)(r->pixel, r->sample, r->dimension, r->seed));
    r->dimension += 1u;
    return convert_float4(h >> 8u) * (1.0f / 16777216.0f);
}

#if defined(RAY_BUNDLES) || defined(PACKET_PATHS)
/* The four uniforms of `dimension` (rng_next4) of sample sample[k] of pixel pixel[k] in lane k
 * (kernels/common.h's lanes: a bundle's samples of one pixel, or a packet's pixels at one
 * sample): pcg4d's integer arithmetic lane by lane. */
inline void lane_uniforms(uintb pixel, uintb sample, uint dimension, uint seed, floatb* u) {
    uintb x = pixel, y = sample, z = (uintb)(dimension);
    uintb w = (uintb)(seed);
    PCG4D(x, y, z, w);
    u[0] = convert_floatb(x >> 8u) * (1.0f / 16777216.0f);
    u[1] = convert_floatb(y >> 8u) * (1.0f / 16777216.0f);
    u[2] = convert_floatb(z >> 8u) * (1.0f / 16777216.0f);
    u[3] = convert_floatb(w >> 8u) * (1.0f / 16777216.0f);
}

/* The two draws of a path vertex (rng_next4 of dimensions `dimension` and `dimension` + 1: the
 * camera takes 0, every vertex before takes two) of the lanes 0 .. count - 1, for
 * path_step_given (kernels/path.cl). For the first vertices of a bundle, against each path
 * drawing its own: 1.025-1.035x on the 1M-triangle render (16 lanes, one process, same image);
 * for the second vertices, fewer of which are left, 1.00x more. */
inline void vertex_draws(uintb pixel, uintb sample, uint dimension, uint seed, int count,
                         float4 (*drawn)[2]) {
    for (int d = 0; d < 2; ++d) {
        floatb u[4];
        lane_uniforms(pixel, sample, dimension + (uint)d, seed, u);
        float lane_u[4][LANES];
        for (int i = 0; i < 4; ++i) vstoreb(u[i], 0, lane_u[i]);
        for (int k = 0; k < count; ++k) {
            drawn[k][d] = (float4)(lane_u[0][k], lane_u[1][k], lane_u[2][k], lane_u[3][k]);
        }
    }
}
#endif

#ifdef TEST_KERNELS /* tests/harness.py builds it; renders leave it out */
__kernel void rng_fill(uint pixel_count, uint sample, uint dimension, uint seed,
                       __global float4* out) {
    uint i = get_global_id(0);
    if (i >= pixel_count) return;
    Rng r = rng_make(i, sample, seed);
    r.dimension = dimension;
    out[i] = rng_next4(&r);
}
#endif
