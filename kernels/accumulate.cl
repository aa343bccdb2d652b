/* One sample pass: each work item owns one pixel and adds samples [sample_begin, sample_end)
 * in order with Welford's update, so the result is the same for any split into passes.
 * NaN/Inf samples are counted and left out. */

inline void welford_add(PixelStats* st, float3 x) {
    float n = st->count + 1.0f;
    float3 mean = V3(st->mean);
    float3 delta = x - mean;
    mean += delta / n;
    float3 m2 = V3(st->m2) + delta * (x - mean);
    st->count = n;
    st->mean[0] = mean.x; st->mean[1] = mean.y; st->mean[2] = mean.z;
    st->m2[0] = m2.x; st->m2[1] = m2.y; st->m2[2] = m2.z;
}

__kernel void render_pass(SCENE_ARGS, __global const Camera* camera, uint sample_begin,
                          uint sample_end, uint seed, __global PixelStats* stats
#ifdef AOV_ALBEDO
                          , __global float* albedo_out
#endif
#ifdef AOV_NORMAL
                          , __global float* normal_out
#endif
) {
    uint pixel = get_global_id(0);
    uint width = (uint)camera->width;
    if (pixel >= width * (uint)camera->height) return;
    SCENE_INIT;
    uint x = pixel % width, y = pixel / width;
    PixelStats st = stats[pixel];
#ifdef AOV_ALBEDO
    float3 albedo_sum = (float3)(0.0f);
#endif
#ifdef AOV_NORMAL
    float3 normal_sum = (float3)(0.0f);
#endif
    for (uint s = sample_begin; s < sample_end; ++s) {
        Rng rng = rng_make(pixel, s, seed);
        float4 u = rng_next4(&rng);
        Ray ray = camera_ray(camera, (float)x + u.x, (float)y + u.y, u.zw);
        PathAovs aovs;
        float3 L = trace_path(&scene, ray, &rng, &aovs);
        if (all_finite(L)) {
            welford_add(&st, L);
        } else {
            st.dropped += 1.0f;
        }
#ifdef AOV_ALBEDO
        albedo_sum += aovs.albedo;
#endif
#ifdef AOV_NORMAL
        normal_sum += aovs.normal;
#endif
    }
    stats[pixel] = st;
#ifdef AOV_ALBEDO
    vstore3(vload3(pixel, albedo_out) + albedo_sum, pixel, albedo_out);
#endif
#ifdef AOV_NORMAL
    vstore3(vload3(pixel, normal_out) + normal_sum, pixel, normal_out);
#endif
}
