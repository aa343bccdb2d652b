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

/* A finished sample of a pixel: into its statistics, or counted and dropped if not finite. */
inline void add_sample(PixelStats* st, float3 radiance) {
    if (all_finite(radiance)) {
        welford_add(st, radiance);
    } else {
        st->dropped += 1.0f;
    }
}

/* render_pass's arguments; the AOV sums only where asked for. */
#ifdef AOV_ALBEDO
#define ALBEDO_ARG , __global float *albedo_out
#else
#define ALBEDO_ARG
#endif
#ifdef AOV_NORMAL
#define NORMAL_ARG , __global float *normal_out
#else
#define NORMAL_ARG
#endif
#define RENDER_PASS_ARGS                                                                        \
    SCENE_ARGS, __global const Camera *camera, uint sample_begin, uint sample_end, uint seed,    \
        __global PixelStats *stats ALBEDO_ARG NORMAL_ARG

#ifndef PACKET_PATHS
__kernel void render_pass(RENDER_PASS_ARGS) {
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
        vertex_draws(pixel, s0, 0, seed, count, drawn);
        Surface surfaces[BUNDLE_RAYS];
        int computed = 0;
#if defined(HAS_TRIANGLES) && !defined(HAS_ANISOTROPY)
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
            add_sample(&st, path[k].radiance);
#ifdef AOV_ALBEDO
            albedo_sum += path[k].aovs.albedo;
#endif
#ifdef AOV_NORMAL
            normal_sum += path[k].aovs.normal;
#endif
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
#else
        float3 L = trace_path(&scene, ray, &rng, &aovs);
#endif
        add_sample(&st, L);
#ifdef AOV_ALBEDO
        albedo_sum += aovs.albedo;
#endif
#ifdef AOV_NORMAL
        normal_sum += aovs.normal;
#endif
    }
#endif
    stats[pixel] = st;
#ifdef AOV_ALBEDO
    vstore3(vload3(pixel, albedo_out) + albedo_sum, pixel, albedo_out);
#endif
#ifdef AOV_NORMAL
    vstore3(vload3(pixel, normal_out) + normal_sum, pixel, normal_out);
#endif
}
#else /* PACKET_PATHS: work item i owns the pixels i * PACKET_LANES + lane */

__kernel void render_pass(RENDER_PASS_ARGS) {
    uint width = (uint)camera->width;
    uint pixel_count = width * (uint)camera->height;
    uint first = get_global_id(0) * PACKET_LANES;
    if (first >= pixel_count) return;
    SCENE_INIT;
    int lanes = (int)min((uint)PACKET_LANES, pixel_count - first);
    PixelStats st[PACKET_LANES];
    float3 albedo_sum[PACKET_LANES], normal_sum[PACKET_LANES];
    for (int k = 0; k < lanes; ++k) {
        st[k] = stats[first + k];
        albedo_sum[k] = (float3)(0.0f);
        normal_sum[k] = (float3)(0.0f);
    }
    for (uint s = sample_begin; s < sample_end; ++s) {
        PathState path[PACKET_LANES];
        for (int k = 0; k < PACKET_LANES; ++k) {
            uint pixel = first + (uint)k;
            if (k < lanes) {
                Rng rng = rng_make(pixel, s, seed);
                float4 u = rng_next4(&rng);
                uint x = pixel % width, y = pixel / width;
                path[k] = path_start(camera_ray(camera, (float)x + u.x, (float)y + u.y, u.zw), rng);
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
            floatp t, u, v;
            intp shape, blocked = (intp)(0);
            if (!any_shadow) {
                shape = intersect_packet(&scene, &rays, vloadp(0, tmax), false, &t, &u, &v);
            } else if (!any_alive) {
                shape = intersect_packet(&scene, &shadow_rays, vloadp(0, shadow_tmax), true, &t, &u,
                                         &v);
                blocked = shape >= 0;
            } else {
                shape = intersect_occlude_packet(&scene, &rays, vloadp(0, tmax), &shadow_rays,
                                                 vloadp(0, shadow_tmax), &t, &blocked);
            }
            float t_lane[PACKET_LANES];
            int shape_lane[PACKET_LANES], blocked_lane[PACKET_LANES];
            vstorep(t, 0, t_lane);
            vstorep(shape, 0, shape_lane);
            if (any_shadow) {
                vstorep(blocked, 0, blocked_lane);
                for (int k = 0; k < PACKET_LANES; ++k) {
                    if (shadow[k].pending && !blocked_lane[k]) {
                        path[k].radiance += shadow[k].contribution;
                    }
                }
            }
            if (!any_alive) break;
            for (int k = 0; k < PACKET_LANES; ++k) {
                shadow[k].pending = false;
                if (!path[k].alive) continue;
                /* (u, v) are read for triangles only, which packet scenes have none of */
                Hit hit = {t_lane[k], shape_lane[k], 0.0f, 0.0f};
                path_step(&scene, &path[k], shape_lane[k] >= 0, hit, &shadow[k]);
            }
        }
        for (int k = 0; k < lanes; ++k) {
            add_sample(&st[k], path[k].radiance);
            albedo_sum[k] += path[k].aovs.albedo;
            normal_sum[k] += path[k].aovs.normal;
        }
    }
    for (int k = 0; k < lanes; ++k) {
        uint pixel = first + (uint)k;
        stats[pixel] = st[k];
#ifdef AOV_ALBEDO
        vstore3(vload3(pixel, albedo_out) + albedo_sum[k], pixel, albedo_out);
#endif
#ifdef AOV_NORMAL
        vstore3(vload3(pixel, normal_out) + normal_sum[k], pixel, normal_out);
#endif
    }
}
#endif /* PACKET_PATHS */
