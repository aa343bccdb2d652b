/* Counter-based random numbers: every value is a hash of (pixel, sample index, dimension,
 * seed), so a sample's random numbers do not depend on which pass or thread computed it.
 * The hash is pcg4d (Jarzynski and Olano, "Hash Functions for GPU Rendering", JCGT 2020). */

typedef struct Rng {
    uint pixel, sample, dimension, seed;
} Rng;

inline uint4 pcg4d(uint4 v) {
    v = v * 1664525u + 1013904223u;
    v.x += v.y * v.w;
    v.y += v.z * v.x;
    v.z += v.x * v.y;
    v.w += v.y * v.z;
    v ^= v >> 16u;
    v.x += v.y * v.w;
    v.y += v.z * v.x;
    v.z += v.x * v.y;
    v.w += v.y * v.z;
    return v;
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
