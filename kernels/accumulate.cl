/* One sample pass: each work item owns one pixel (a packet kernel's, PACKET_LANES pixels) and
 * adds samples [sample_begin, sample_end) in order with Welford's update, so the result is the
 * same for any split into passes. The pixels are all of them, or those of the adaptive
 * sampler's active list (kernels/adaptive.cl) when use_active is set. NaN/Inf samples are
 * counted and left out. */

/* Welford's update with the mean kept as a float-float pair (hi + lo): delta = x - mean to the
 * precision of the difference, then mean += delta / n as an exact two-sum whose rounding error
 * goes to lo. */
inline void welford_add(PixelStats* st, float3 x) {
    float n = st->count + 1.0f;
    float3 hi = V3(st->mean), lo = V3(st->mean_lo);
    float3 delta = (x - hi) - lo;
    float3 step = delta / n;
    float3 sum = hi + step;
    float3 back = sum - hi;
    lo += (hi - (sum - back)) + (step - back);
    hi = sum + lo;
    lo -= hi - sum;
    float3 m2 = V3(st->m2) + delta * ((x - hi) - lo);
    st->count = n;
    st->mean[0] = hi.x; st->mean[1] = hi.y; st->mean[2] = hi.z;
    st->mean_lo[0] = lo.x; st->mean_lo[1] = lo.y; st->mean_lo[2] = lo.z;
    st->m2[0] = m2.x; st->m2[1] = m2.y; st->m2[2] = m2.z;
}

/* Everything a pass adds to one pixel: its statistics, and the feature buffers asked for
 * (each compiled only with its flag, so a render without them pays nothing):
 *   HALF_BUFFERS: the means of the even- and of the odd-indexed samples and their counts (the
 *     two half buffers; each its own mean, since one derived from the other and the full mean
 *     cancels badly after a firefly);
 *   AOV_ALBEDO, AOV_NORMAL: sums of the feature over all samples taken (dropped ones too);
 *   AOV_VARIANCE: their sums of squares, for the features' variance. */
typedef struct PixelAccum {
    PixelStats st;
#ifdef HALF_BUFFERS
    float4 halves[2]; /* even, odd: mean, count */
#endif
    float3 albedo_sum, albedo_sq, normal_sum, normal_sq;
} PixelAccum;

#ifdef HALF_BUFFERS
#define HALF_PARAM , __global float4 *half_out
#define HALF_NAME , half_out
#else
#define HALF_PARAM
#define HALF_NAME
#endif
#ifdef AOV_ALBEDO
#define ALBEDO_PARAM , __global float *albedo_out, __global float *albedo_sq_out
#define ALBEDO_NAME , albedo_out, albedo_sq_out
#else
#define ALBEDO_PARAM
#define ALBEDO_NAME
#endif
#ifdef AOV_NORMAL
#define NORMAL_PARAM , __global float *normal_out, __global float *normal_sq_out
#define NORMAL_NAME , normal_out, normal_sq_out
#else
#define NORMAL_PARAM
#define NORMAL_NAME
#endif
/* the per-pixel buffers, as parameters and as arguments */
#define ACCUM_PARAMS __global PixelStats *stats HALF_PARAM ALBEDO_PARAM NORMAL_PARAM
#define ACCUM_NAMES stats HALF_NAME ALBEDO_NAME NORMAL_NAME

inline PixelAccum accum_begin(ACCUM_PARAMS, uint pixel) {
    PixelAccum a;
    a.st = stats[pixel];
#ifdef HALF_BUFFERS
    a.halves[0] = half_out[2 * pixel];
    a.halves[1] = half_out[2 * pixel + 1];
#endif
    /* the running sums themselves, so that they add in sample order whatever the passes */
    a.albedo_sum = a.albedo_sq = a.normal_sum = a.normal_sq = (float3)(0.0f);
#ifdef AOV_ALBEDO
    a.albedo_sum = vload3(pixel, albedo_out);
#ifdef AOV_VARIANCE
    a.albedo_sq = vload3(pixel, albedo_sq_out);
#endif
#endif
#ifdef AOV_NORMAL
    a.normal_sum = vload3(pixel, normal_out);
#ifdef AOV_VARIANCE
    a.normal_sq = vload3(pixel, normal_sq_out);
#endif
#endif
    return a;
}

/* A finished sample of a pixel: into its statistics, or counted and dropped if not finite. */
inline void accum_add(PixelAccum* a, float3 radiance, PathAovs aovs, uint sample) {
    if (all_finite(radiance)) {
        welford_add(&a->st, radiance);
#ifdef HALF_BUFFERS
        float4 h = a->halves[sample & 1u];
        float n = h.w + 1.0f;
        a->halves[sample & 1u] = (float4)(h.xyz + (radiance - h.xyz) / n, n);
#endif
    } else {
        a->st.dropped += 1.0f;
    }
    a->albedo_sum += aovs.albedo;
    a->normal_sum += aovs.normal;
#ifdef AOV_VARIANCE
    a->albedo_sq += aovs.albedo * aovs.albedo;
    a->normal_sq += aovs.normal * aovs.normal;
#endif
}

inline void accum_end(const PixelAccum* a, ACCUM_PARAMS, uint pixel) {
    stats[pixel] = a->st;
#ifdef HALF_BUFFERS
    half_out[2 * pixel] = a->halves[0];
    half_out[2 * pixel + 1] = a->halves[1];
#endif
#ifdef AOV_ALBEDO
    vstore3(a->albedo_sum, pixel, albedo_out);
#ifdef AOV_VARIANCE
    vstore3(a->albedo_sq, pixel, albedo_sq_out);
#endif
#endif
#ifdef AOV_NORMAL
    vstore3(a->normal_sum, pixel, normal_out);
#ifdef AOV_VARIANCE
    vstore3(a->normal_sq, pixel, normal_sq_out);
#endif
#endif
}

/* render_pass's arguments: work item i renders the pixel of index active[i] (or i without a
 * list) in the buffers, which hold the pixels from pixel_offset on in raster order: the whole
 * image (offset 0), or a band of rows of it (a tile of a distributed render, pyrt/distributed.py;
 * random numbers and camera rays take the image's pixel index, so a tile's pixels are those
 * of the whole render bit for bit) */
#define PASS_ARGS                                                                               \
    __global const Camera *camera, uint sample_begin, uint sample_end, uint seed,                \
        __global const uint *active, uint item_count, uint use_active, uint pixel_offset,       \
        ACCUM_PARAMS
#define PASS_NAMES                                                                              \
    camera, sample_begin, sample_end, seed, active, item_count, use_active, pixel_offset,       \
        ACCUM_NAMES
#define RENDER_PASS_ARGS SCENE_ARGS, PASS_ARGS

/* The work of one work item, in a function that is not inlined into render_pass: PoCL copies
 * the kernel's body into each of its work-group launchers, so a kernel of one call is
 * optimized and compiled once, not three times (the cold build, benchmarks/README.md). It
 * takes the item's index: work-item functions (get_global_id) would make PoCL inline it. */
#define RENDER_PASS_KERNEL(item_of_id)                                                          \
    __kernel void render_pass(RENDER_PASS_ARGS) {                                               \
        SCENE_INIT;                                                                             \
        render_items(&scene, PASS_NAMES, (uint)(item_of_id));                                  \
    }

inline uint pixel_of(__global const uint* active, uint use_active, uint item) {
    return use_active ? active[item] : item;
}

#ifndef PACKET_PATHS
__attribute__((noinline)) void render_items(const SceneData* scene_data, PASS_ARGS, uint item) {
    if (item >= item_count) return;
    uint index = pixel_of(active, use_active, item);
    uint pixel = pixel_offset + index;
    uint width = (uint)camera->width;
    SceneData scene = *scene_data;
    uint x = pixel % width, y = pixel / width;
    PixelAccum acc = accum_begin(ACCUM_NAMES, index);
#ifdef RAY_BUNDLES
    /* BUNDLE_RAYS samples at a time: their camera rays, then their first shadow rays, as
     * bundles, then their bounce rays as a loose bundle (kernels/bundle.cl); the rest of each
     * path ray by ray */
    for (uint s0 = sample_begin; s0 < sample_end; s0 += BUNDLE_RAYS) {
        int count = (int)min((uint)BUNDLE_RAYS, sample_end - s0);
        PathState path[BUNDLE_RAYS];
        Ray rays[BUNDLE_RAYS];
        Rng rngs[BUNDLE_RAYS];
        camera_rays(camera, pixel, x, y, s0, count, seed, rays, rngs);
        for (int k = 0; k < count; ++k) path[k] = path_start(rays[k], rngs[k]);
        Hit hits[BUNDLE_RAYS];
        int found = intersect_rays(&scene, rays, count, hits);
        ShadowQuery shadow[BUNDLE_RAYS];
        Ray shadow_rays[BUNDLE_RAYS];
        float shadow_t[BUNDLE_RAYS];
        int pending = 0;
        /* the first vertices' random numbers, and their surfaces where they are triangles, in
         * vector code */
        float4 drawn[BUNDLE_RAYS][2];
        vertex_draws((uintb)(pixel), (uintb)(s0) + LANE_INDEX, 1u, seed, count, drawn);
        Surface surfaces[BUNDLE_RAYS];
        int computed = 0;
#if defined(HAS_TRIANGLES) && !defined(HAS_ANISOTROPY) && !defined(HAS_TEXTURES)
        for (int k = 0; k < count; ++k) {
            if (((found >> k) & 1) && hits[k].primitive >= scene.shape_count) computed |= 1 << k;
        }
        if (computed) triangle_surfaces(&scene, hits, computed, surfaces);
#endif
        for (int k = 0; k < count; ++k) {
            const Surface* given = (computed >> k) & 1 ? &surfaces[k] : NULL;
            path_step_given(&scene, &path[k], (found >> k) & 1, hits[k], given, drawn[k],
                            &shadow[k]);
            if (shadow[k].pending) {
                pending |= 1 << k;
                shadow_rays[k] = shadow[k].ray;
                shadow_t[k] = shadow[k].max_t;
            }
        }
        int visible_bits = pending & ~occluded_rays(&scene, shadow_rays, shadow_t, pending);
        /* the bounce rays from the first hits, of the paths that go on, as a loose bundle */
        Ray bounce[BUNDLE_RAYS];
        int lane_of[BUNDLE_RAYS];
        int bounces = 0;
        for (int k = 0; k < count; ++k) {
            if ((visible_bits >> k) & 1) path[k].radiance += shadow[k].contribution;
            if (path[k].alive) {
                bounce[bounces] = path[k].ray;
                lane_of[bounces++] = k;
            }
        }
        int bounce_found = 0;
        if (bounces > 1) {
            bounce_found = intersect_loose(&scene, bounce, bounces, hits);
        } else if (bounces == 1) {
            bounce_found = intersect_scene(&scene, bounce[0], INF_F, false, &hits[0]) ? 1 : 0;
        }
        for (int j = 0; j < bounces; ++j) {
            path_vertex(&scene, &path[lane_of[j]], (bounce_found >> j) & 1, hits[j]);
        }
        for (int k = 0; k < count; ++k) {
            continue_path(&scene, &path[k]);
            accum_add(&acc, path[k].radiance, path[k].aovs, s0 + (uint)k);
        }
    }
#else
    for (uint s = sample_begin; s < sample_end; ++s) {
        Rng rng = rng_make(pixel, s, seed);
        float4 u = rng_next4(&rng);
        Ray ray = camera_ray(camera, (float)x + u.x, (float)y + u.y, u.zw);
        PathAovs aovs;
#ifdef INTEGRATOR_VOLPATH
        float3 L = trace_volpath(&scene, ray, &rng, camera->medium, &aovs);
#elif defined(INTEGRATOR_AO) || defined(INTEGRATOR_NORMALS)
        aovs = aovs_start();
        float3 L = trace_utility(&scene, ray, &rng);
#else
        float3 L = trace_path(&scene, ray, &rng, &aovs);
#endif
        accum_add(&acc, L, aovs, s);
    }
#endif
    accum_end(&acc, ACCUM_NAMES, index);
}
RENDER_PASS_KERNEL(get_global_id(0))
#else /* PACKET_PATHS: work item i owns the items i * PACKET_LANES + lane */

__attribute__((noinline)) void render_items(const SceneData* scene_data, PASS_ARGS, uint first) {
    uint width = (uint)camera->width;
    if (first >= item_count) return;
    SceneData scene = *scene_data;
    int lanes = (int)min((uint)PACKET_LANES, item_count - first);
    uint pixels[PACKET_LANES], indices[PACKET_LANES];
    PixelAccum acc[PACKET_LANES];
    for (int k = 0; k < PACKET_LANES; ++k) {
        /* lanes past the last item repeat its pixel: their values are never used */
        indices[k] = pixel_of(active, use_active, first + (uint)min(k, lanes - 1));
        pixels[k] = pixel_offset + indices[k];
        if (k < lanes) acc[k] = accum_begin(ACCUM_NAMES, indices[k]);
    }
    uintb pixel_lanes = vload8(0, pixels); /* PACKET_LANES is 8 */
    floatb x_lanes = convert_floatb(pixel_lanes % width), y_lanes = convert_floatb(pixel_lanes / width);
    for (uint s = sample_begin; s < sample_end; ++s) {
        /* the lanes' camera draws and rays in vector code, camera_ray's values */
        floatb u[4];
        lane_uniforms(pixel_lanes, (uintb)(s), 0u, seed, u);
        Ray camera_lanes[PACKET_LANES];
        lane_camera_rays(camera, x_lanes + u[0], y_lanes + u[1], u[2], u[3], lanes, camera_lanes);
        PathState path[PACKET_LANES];
        for (int k = 0; k < PACKET_LANES; ++k) {
            if (k < lanes) {
                Rng rng = rng_make(pixels[k], s, seed);
                rng.dimension = 1u; /* after the camera's draw */
                path[k] = path_start(camera_lanes[k], rng);
            } else {
                path[k].alive = false;
                path[k].ray = NO_RAY; /* traced masked: any ray will do */
            }
        }
        ShadowQuery shadow[PACKET_LANES];
        for (int k = 0; k < PACKET_LANES; ++k) {
            shadow[k].pending = false;
            shadow[k].ray = NO_RAY;
        }
        for (;;) {
            /* the rays of the paths and the shadow rays of the previous vertices as packets;
             * a lane without a live one keeps a stale ray, which tmax < 0 masks */
            float tmax[PACKET_LANES], shadow_tmax[PACKET_LANES];
            bool any_alive = false, any_shadow = false;
            for (int k = 0; k < PACKET_LANES; ++k) {
                tmax[k] = path[k].alive ? INF_F : -1.0f;
                any_alive |= path[k].alive;
                bool pending = shadow[k].pending;
                shadow_tmax[k] = pending ? shadow[k].max_t : -1.0f;
                any_shadow |= pending;
            }
            if (!any_alive && !any_shadow) break;
            RayPacket rays = ray_packet(LANES_OF(path, .ray));
            RayPacket shadow_rays = ray_packet(LANES_OF(shadow, .ray));
            floatb t, u, v;
            intb shape, blocked = (intb)(0);
            if (!any_shadow) {
                shape = intersect_packet(&scene, &rays, vloadb(0, tmax), false, &t, &u, &v);
            } else if (!any_alive) {
                shape = intersect_packet(&scene, &shadow_rays, vloadb(0, shadow_tmax), true, &t, &u,
                                         &v);
                blocked = shape >= 0;
            } else {
                shape = intersect_occlude_packet(&scene, &rays, vloadb(0, tmax), &shadow_rays,
                                                 vloadb(0, shadow_tmax), &t, &blocked);
            }
            float t_lane[PACKET_LANES];
            int shape_lane[PACKET_LANES], blocked_lane[PACKET_LANES];
            vstoreb(t, 0, t_lane);
            vstoreb(shape, 0, shape_lane);
            if (any_shadow) {
                vstoreb(blocked, 0, blocked_lane);
                for (int k = 0; k < PACKET_LANES; ++k) {
                    if (shadow[k].pending && !blocked_lane[k]) {
                        path[k].radiance += shadow[k].contribution;
                    }
                }
            }
            if (!any_alive) break;
            /* the live paths are at one depth, so their vertices' draws share a dimension:
             * drawn for all lanes in vector code (a lane at another dimension, which none is,
             * would draw its own) */
            uint dimension = 0u;
            for (int k = PACKET_LANES - 1; k >= 0; --k) {
                if (path[k].alive) dimension = path[k].rng.dimension;
            }
            float4 drawn[PACKET_LANES][2];
            vertex_draws(pixel_lanes, (uintb)(s), dimension, seed, PACKET_LANES, drawn);
#ifdef HAS_ENVMAP
            /* the map's lines that the lanes' escapes and light samples read, prefetched
             * for all lanes before any waits on them (kernels/lights.cl) */
            int envmap_row[PACKET_LANES];
            bool escaping[PACKET_LANES];
            for (int k = 0; k < PACKET_LANES; ++k) escaping[k] = path[k].alive && shape_lane[k] < 0;
            envmap_prefetch_escapes(&scene, rays.dx, rays.dy, rays.dz, escaping);
            for (int k = 0; k < PACKET_LANES; ++k) {
                envmap_row[k] = -1;
                if (path[k].alive && shape_lane[k] >= 0 && path[k].depth < MAX_BOUNCES &&
                    path[k].rng.dimension == dimension) {
                    envmap_row[k] = envmap_prefetch_draw(&scene, drawn[k][0]);
                }
            }
            for (int k = 0; k < PACKET_LANES; ++k) {
                if (envmap_row[k] >= 0) envmap_prefetch_cell(&scene, drawn[k][0], envmap_row[k]);
            }
#endif
            for (int k = 0; k < PACKET_LANES; ++k) {
                shadow[k].pending = false;
                if (!path[k].alive) continue;
                /* (u, v) are read for triangles only, which packet scenes have none of */
                Hit hit = {t_lane[k], shape_lane[k], 0.0f, 0.0f};
                const float4* given = path[k].rng.dimension == dimension ? drawn[k] : NULL;
                path_step_given(&scene, &path[k], shape_lane[k] >= 0, hit, NULL, given, &shadow[k]);
            }
        }
        for (int k = 0; k < lanes; ++k) accum_add(&acc[k], path[k].radiance, path[k].aovs, s);
    }
    for (int k = 0; k < lanes; ++k) accum_end(&acc[k], ACCUM_NAMES, indices[k]);
}
RENDER_PASS_KERNEL(get_global_id(0) * PACKET_LANES)
#endif /* PACKET_PATHS */

#ifdef TEST_KERNELS /* tests/test_adaptive.py: given samples through accum_add, one pixel */
__kernel void accumulate_samples(__global const float* samples, uint count, uint first_index,
                                 __global PixelStats* stats_out, __global float4* halves_out) {
    if (get_global_id(0) != 0) return;
    PixelAccum a;
    a.st = stats_out[0];
#ifdef HALF_BUFFERS
    a.halves[0] = halves_out[0];
    a.halves[1] = halves_out[1];
#endif
    PathAovs aovs;
    aovs.albedo = aovs.normal = (float3)(0.0f);
    for (uint i = 0; i < count; ++i) accum_add(&a, vload3(i, samples), aovs, first_index + i);
    stats_out[0] = a.st;
#ifdef HALF_BUFFERS
    halves_out[0] = a.halves[0];
    halves_out[1] = a.halves[1];
#endif
}
#endif
