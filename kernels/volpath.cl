/* The volumetric path tracer (INTEGRATOR_VOLPATH): next-event estimation at every
 * non-specular vertex, in media and on surfaces, combined with phase-function or BSDF sampling
 * and with spectral MIS over the RGB channels by the balance heuristic (kernels/media.cl
 * explains beta, r_u and r_l). MAX_BOUNCES counts real scattering events, in media and at
 * surfaces other than transparent ones (as Mitsuba's max_depth - 1): null boundaries and
 * null collisions are not bounces. Scenes with media or transparent surfaces always use it. */

#ifdef INTEGRATOR_VOLPATH

/* Emission found by a sampled ray: the unidirectional strategy's share. light_pdf is the
 * solid-angle pdf (selection included) with which light sampling from the previous vertex
 * gives the same direction; a specular bounce had no light-sampling alternative. */
inline float3 emission_found(float3 beta, float3 r_u, float3 r_l, bool specular, float light_pdf,
                             float3 le) {
    float3 denom = specular ? r_u : r_u + r_l * light_pdf;
    return beta * le / mean3(denom);
}

#ifdef EQUIANGULAR
/* What the next-event estimate at a free flight's scattering point needs to weigh itself
 * against equiangular sampling of the same segment (kernels/media.cl): the segment, the
 * point's s on it, the path's r_u before the flight and the hero's density of scattering at
 * s, which the flight divided by. */
typedef struct FlightMis {
    MediumSegment segment;
    float s;
    float3 r_u_before;
    float density_hero;
} FlightMis;
#else
typedef struct FlightMis {
    int unused;
} FlightMis;
#endif

/* The next-event estimate from a vertex at p, added to *radiance: a surface vertex where
 * frame is given (mat seen from wo, offset along ng, at surface `sf`, whose boundary a light
 * sampled through it is seen across), else a medium vertex (the phase function `g` about
 * dir; `flight`, or NULL, where it is a free flight's that equiangular sampling competes
 * with). `crossed`: the crossings at a surface vertex's point (kernels/media.cl), or NULL. */
inline void next_event(const SceneData* scene, float3 p, const Frame* frame, float g, float3 dir,
                       MaterialRef mat, const Surface* sf, float3 wo, float3 ng,
                       const FlightMis* flight, const MediumStack* media,
                       const Crossings* crossed, int hero, float3 beta, float3 r_u, float4 u,
                       int depth, uint counts, Rng* rng, float3* radiance) {
    LightSample ls;
    bool on_surface = frame != NULL;
    float3 origin = on_surface ? offset_origin(p, ng, ng) : p;
    if (!sample_light(scene, origin, u, depth, counts, &ls)) return;
    float3 f;
    float scatter_pdf;
    if (on_surface) {
        float3 wi = to_local(*frame, ls.wi);
        if (!(dot(ls.wi, ng) * wi.z > 0.0f)) return; /* same side of both normals */
        f = bsdf_eval(mat, wo, wi);
        scatter_pdf = bsdf_pdf(mat, wo, wi);
        if (dot(ls.wi, ng) < 0.0f) origin = offset_origin(p, ng, ls.wi);
    } else {
        scatter_pdf = hg_pdf(g, dir, ls.wi);
        f = (float3)(scatter_pdf);
    }
    if (is_black(f)) return;
    Ray shadow = {origin, ls.wi};
    float max_t = isinf(ls.dist) ? INF_F : ls.dist * (1.0f - 1e-4f);
    float gap = on_surface ? spawn_gap(p, origin, ng, ls.wi) : 0.0f;
    float3 seg_u = (float3)(1.0f), seg_l = (float3)(1.0f);
    MediumStack shadow_media = *media;
    if (crossed) turn_back(scene, crossed, &shadow_media, ls.wi);
    /* a light behind a transmitting surface is seen through it, in the far side's medium */
    if (on_surface && dot(ls.wi, ng) * wo.z < 0.0f) {
        cross_boundary(scene, &shadow_media, sf->material, sf->ng, ls.wi);
    }
    float3 tr =
        shadow_transmittance(scene, shadow, max_t, gap, shadow_media, hero, depth, counts, rng,
                             &seg_u, &seg_l);
    if (is_black(tr)) return;
    float3 denom = r_u * (ls.pdf * seg_l + (ls.delta ? 0.0f : scatter_pdf) * seg_u);
#ifdef EQUIANGULAR
    if (flight && ls.delta && !isinf(ls.dist)) { /* a point or spot light: also equiangular */
        float eq = equiangular_pdf(&flight->segment, p + ls.wi * ls.dist, flight->s);
        denom += flight->r_u_before * (eq / flight->density_hero) * ls.pdf * seg_l;
    }
#endif
    float3 contribution = beta * f * tr * ls.li / mean3(denom);
    if (all_finite(contribution)) *radiance += contribution;
}

#ifdef EQUIANGULAR
/* The equiangular strategy's estimate for the medium segment seg of m (kernels/media.cl): a
 * light picked as next_event picks one; for a delta point or spot light, a point on the
 * segment sampled toward it and the light's single scattering from there, weighted by the
 * balance heuristic against the free flight's estimate of the same (light, s), over the
 * channels (beta, r_u: the path before the segment). */
inline void equiangular_event(const SceneData* scene, __global const Medium* m,
                              const MediumSegment* seg, const MediumStack* media, int hero,
                              int depth, uint counts, float3 beta, float3 r_u, Rng* rng,
                              float3* radiance) {
    float4 u = rng_next4(rng);
    if (scene->light_count == 0) return;
    __global const Light* l = &scene->lights[pick_light(scene, u.xy)];
    if (l->primitive >= 0 || (l->type != LIGHT_POINT && l->type != LIGHT_SPOT)) return;
    float s, pdf;
    if (!equiangular_sample(seg, V3(l->position), u.z, &s, &pdf)) return;
    float3 p = seg->start + s * seg->dir;
    LightSample ls;
    if (!sample_point_light(l, p, &ls)) return;
    float3 density = scatter_density(m, s);
    float3 f = density * hg_pdf(m->g, seg->dir, ls.wi);
    if (is_black(f)) return;
    Ray shadow = {p, ls.wi};
    float3 seg_u = (float3)(1.0f), seg_l = (float3)(1.0f);
    float3 tr = shadow_transmittance(scene, shadow, ls.dist * (1.0f - 1e-4f), 0.0f, *media, hero,
                                     depth, counts, rng, &seg_u, &seg_l);
    if (is_black(tr)) return;
    float3 denom = r_u * (density + pdf) * l->pmf * seg_l;
    float3 contribution = beta * f * tr * ls.li / mean3(denom);
    if (all_finite(contribution)) *radiance += contribution;
}
#endif

/* Russian roulette after the scattering event that made `depth` (as kernels/path.cl), on the
 * path's MIS-weighted throughput beta / mean(r_u): false if the path ends. */
inline bool russian_roulette(int depth, float3 r_u, float u, float3* beta) {
#ifdef RUSSIAN_ROULETTE
    if (depth >= RR_START_DEPTH) {
        float q = fmin(max_component(*beta / mean3(r_u)), 0.95f);
        if (u >= q) return false;
        *beta /= q;
    }
#endif
    return true;
}

#if defined(PATH_AOVS) && defined(HAS_MEDIA)
/* A real collision in medium m (scattering, or absorption: the choice between them is the
 * medium's Russian roulette on its albedo) is a non-delta vertex for the AOVs
 * (kernels/path.cl): the single-scattering albedo sigma_s / sigma_t, and as normal the
 * direction back along the ray (Cycles' choice for volumes). */
inline void aov_medium(PathAovs* a, __global const Medium* m, float3 dir) {
    if (a->done) return;
    float3 sigma_s = V3(m->sigma_s), sigma_t = sigma_s + V3(m->sigma_a);
    float3 albedo = (float3)(sigma_t.x > 0.0f ? sigma_s.x / sigma_t.x : 0.0f,
                             sigma_t.y > 0.0f ? sigma_s.y / sigma_t.y : 0.0f,
                             sigma_t.z > 0.0f ? sigma_s.z / sigma_t.z : 0.0f);
    a->albedo = clamp(a->tint * albedo, 0.0f, 1.0f);
    a->normal = -dir;
    a->done = true;
}
#endif

/* One path from the camera ray `ray`, starting in the world medium. */
inline float3 trace_volpath(const SceneData* scene, Ray ray, Rng* rng, int world_medium,
                            PathAovs* aovs) {
    float3 radiance = (float3)(0.0f), beta = (float3)(1.0f);
    float3 r_u = (float3)(1.0f), r_l = (float3)(1.0f);
    float3 prev_p = ray.origin;
    bool specular = true;
    int depth = 0, crossings = 0;
    int ray_kind = 0; /* the light path texture's (kernels/path.cl bounce_ray_kind) */
    uint counts = 0u; /* and its bounce counts (kernels/geometry.cl COUNT_*) */
    MediumStack media = medium_stack(world_medium);
    float gap = 0.0f; /* what the ray's first segment has of medium beyond hit.t (media.cl) */
    Crossings crossed = no_crossings(); /* the surfaces just crossed, which the ray passes */
    *aovs = aovs_start(); /* recorded as kernels/path.cl describes */
#ifdef HAS_CHROMATIC_MEDIA
    int hero = min((int)(rng_next4(rng).x * 3.0f), 2);
#else
    int hero = 0; /* every channel samples alike: r_u and r_l stay grey */
#endif
    for (;;) {
        Hit hit;
        bool found = intersect_passing(scene, ray, INF_F, &crossed, &hit);
#ifdef HAS_MEDIA
        /* a ray that leaves the scene is outside every closed surface, also where a grazing
         * exit was missed, so it cannot carry an interior medium to infinity */
        if (!found) media.depth = 0;
        int medium = medium_now(&media);
        if (medium >= 0) {
            __global const Medium* m = &scene->media[medium];
            float t;
#ifdef EQUIANGULAR
            FlightMis flight;
            flight.segment.start = ray.origin - gap * ray.dir;
            flight.segment.dir = ray.dir;
            flight.segment.length = found ? fmax(hit.t + gap, 0.0f) : INF_F;
            flight.r_u_before = r_u;
            bool equiangular = m->scatters && !m->has_null && depth < MAX_BOUNCES;
            if (equiangular) {
                equiangular_event(scene, m, &flight.segment, &media, hero, depth, counts, beta,
                                  r_u, rng, &radiance);
            }
#endif
            int event = sample_medium(m, found ? fmax(hit.t + gap, 0.0f) : INF_F, hero, rng,
                                      &beta, &r_u, &r_l, &t);
#ifdef PATH_AOVS
            if (event != MEDIUM_PASS) aov_medium(aovs, m, ray.dir);
#endif
            if (event == MEDIUM_ABSORB) break;
            if (event == MEDIUM_SCATTER) {
                if (depth >= MAX_BOUNCES) break;
                float3 p = ray.origin + (t - gap) * ray.dir;
                float4 u_light = rng_next4(rng), u_phase = rng_next4(rng);
                const FlightMis* flight_mis = NULL;
#ifdef EQUIANGULAR
                flight.s = t;
                flight.density_hero = channel(scatter_density(m, t), hero);
                if (equiangular) flight_mis = &flight;
#endif
                next_event(scene, p, NULL, m->g, ray.dir, NULL, NULL, ray.dir, ray.dir,
                           flight_mis, &media, NULL, hero, beta, r_u, u_light, depth, counts,
                           rng, &radiance);
                float pdf;
                float3 wi = hg_sample(m->g, ray.dir, u_phase.xy, &pdf);
                if (!(pdf > 0.0f)) break;
                r_l = r_u / pdf; /* beta *= phase / pdf = 1 */
                specular = false;
                prev_p = p;
                ray.origin = p;
                ray.dir = wi;
                gap = 0.0f;
                crossed = no_crossings();
                depth += 1;
#ifdef HAS_TEX_LIGHT_PATH
                ray_kind = RAY_VOLUME_SCATTER;
#endif
                if (!russian_roulette(depth, r_u, u_phase.z, &beta)) break;
                continue;
            }
            if (is_black(beta)) break;
        }
#endif
        if (!found) {
            float3 background = background_radiance(scene, ray.dir, depth, ray_kind, counts);
#ifdef PATH_AOVS
#ifdef HAS_ENVMAP
            { /* the albedo AOV sees the map's radiance too */
                float unused_pdf;
                aov_escape(aovs, background + envmap_radiance_pdf(scene, ray.dir, &unused_pdf));
            }
#else
            aov_escape(aovs, background);
#endif
#endif
            radiance += beta * background / mean3(r_u);
#ifdef HAS_LIGHT_SUN
            for (int i = 0; i < scene->light_count; ++i) {
                __global const Light* l = &scene->lights[i];
                if (l->type != LIGHT_SUN) break; /* the suns come first */
                float pdf = sun_direction_pdf(l, ray.dir);
                if (pdf > 0.0f) {
                    radiance += emission_found(beta, r_u, r_l, specular, pdf, V3(l->radiance));
                }
            }
#endif
#ifdef HAS_ENVMAP
            { /* the environment map, weighted as in kernels/lights.cl environment_radiance */
                float pdf;
                float3 le = envmap_radiance_pdf(scene, ray.dir, &pdf);
                radiance += emission_found(beta, r_u, r_l, specular, pdf, le);
            }
#endif
            break;
        }
        Surface sf = surface_at(scene, ray, hit);
#ifdef HAS_TEX_LIGHT_PATH
        sf.path_depth = depth;
        sf.ray_kind = ray_kind;
        sf.path_counts = counts;
        sf.ray_length = hit.t + gap; /* from the point the ray left, not its offset origin */
#endif
        int leaf = sf.material;
        float3 wo_world = -ray.dir;
        float leaf_weight = 1.0f; /* a composite's leaf (kernels/mix.cl): weight / probability */
#ifdef HAS_MAT_COMPOSITE
        if (material_is_composite(&scene->materials[leaf])) { /* an extra draw, in composite
                                                                 scenes only */
            float u_pick = rng_next4(rng).x;
            leaf = resolve_material(scene, &sf, dot(sf.ns, wo_world),
                                    dot(sf.ng, wo_world) > 0.0f, &u_pick, &leaf_weight);
        }
#endif
#ifdef HAS_TEXTURES
        const Material shaded = textured_material(scene, leaf, &sf); /* kernels/textures.cl */
        MaterialRef mat = &shaded;
#else
        MaterialRef mat = &scene->materials[leaf];
#endif

        /* A null boundary: through it, into or out of its medium; not a bounce. */
        if (mat->type == MAT_TRANSPARENT) {
            if (++crossings > MAX_NULL_CROSSINGS * (MAX_BOUNCES + 1)) break;
            beta *= leaf_weight * V3(mat->color);
#ifdef PATH_AOVS
            if (!aovs->done) { /* seen through: its colour tints, its normal stands if the path
                                  ends here */
                aovs->tint *= leaf_weight * V3(mat->color);
                aovs->albedo = clamp(aovs->tint, 0.0f, 1.0f);
                aovs->normal = dot(sf.ns, wo_world) >= 0.0f ? sf.ns : -sf.ns;
            }
#endif
#ifdef HAS_TEX_LIGHT_PATH
            counts = count_add(counts, COUNT_TRANSPARENT);
#endif
            pass_through(scene, &media, &crossed, &ray, &gap, hit.t, hit.primitive, &sf, ray.dir);
            continue;
        }
#ifdef PATH_AOVS
        aovs->tint *= leaf_weight;
        aov_surface(aovs, mat, sf, wo_world);
#endif
        if (sf.light >= 0 && dot(sf.ng, wo_world) > 0.0f) {
            __global const Light* l = &scene->lights[sf.light];
            /* the point hit sends its light back along the ray: -ray.dir = wo_world */
            float3 le = light_radiance_at(scene, l, &sf) * emission_scale(l, wo_world);
            float light_pdf =
                specular ? 0.0f : l->pmf * primitive_light_pdf(scene, l, prev_p, sf.p, sf.ng);
            radiance += emission_found(beta, r_u, r_l, specular, light_pdf, le);
        }
        if (mat->type == MAT_EMISSION || depth >= MAX_BOUNCES) break;
        beta *= leaf_weight; /* after the emission: the surface's, not the leaf's */

        /* A surface vertex: as kernels/path.cl, with the media carried along. */
        float3 ns, ng;
        Frame frame = shading_frame(scene, mat, &sf, wo_world, &ns, &ng);
        float3 wo = to_local(frame, wo_world);
        float4 u_light = rng_next4(rng), u_bsdf = rng_next4(rng);
        /* a surface at the point of crossings just made (the floor under a smoke box) */
        const Crossings* here = at_crossings(&crossed, hit.t) ? &crossed : NULL;
        if (!material_is_delta(mat)) {
            next_event(scene, sf.p, &frame, 0.0f, ray.dir, mat, &sf, wo, ng, NULL, &media, here,
                       hero, beta, r_u, u_light, depth, counts, rng, &radiance);
        }
        BsdfSample bs;
        if (!bsdf_sample(mat, wo, u_bsdf, &bs)) break;
        float3 wi_world = to_world(frame, bs.wi);
        bool transmitted = dot(wi_world, sf.ng) * dot(wo_world, sf.ng) < 0.0f;
        if (dot(wi_world, ng) * bs.wi.z <= 0.0f && !material_transmits(mat)) break;
#ifdef PATH_AOVS
        aov_bounce(aovs, mat, wo, &bs);
#endif
        beta *= bs.weight;
        specular = bs.delta != 0;
        if (!specular) r_l = r_u / bs.pdf;
        prev_p = sf.p;
        if (here) turn_back(scene, here, &media, wi_world);
        depth += 1;
#ifdef HAS_TEX_LIGHT_PATH
        ray_kind = bounce_ray_kind(mat, specular, transmitted);
        counts = counts_after(counts, ray_kind);
#endif
        if (!russian_roulette(depth, r_u, u_bsdf.w, &beta)) break;
        if (is_black(beta)) break;
        if (transmitted) {
            pass_through(scene, &media, &crossed, &ray, &gap, hit.t, hit.primitive, &sf, wi_world);
        } else {
            crossed = no_crossings();
            ray.origin = offset_origin(sf.p, sf.ng, wi_world);
            ray.dir = wi_world;
            gap = spawn_gap(sf.p, ray.origin, sf.ng, wi_world);
        }
    }
    return radiance;
}
#endif /* INTEGRATOR_VOLPATH */
