/* Unidirectional path tracing, darts' three flavours selected at build time:
 *   INTEGRATOR_MATS  BSDF sampling only (emission counted where paths hit it),
 *   INTEGRATOR_NEE   light sampling at every non-specular vertex,
 *   INTEGRATOR_MIS   both, weighted by the power (or balance) heuristic.
 * Delta lights can only be reached by light sampling, so every flavour samples them.
 * MAX_BOUNCES scattering events at most; Russian roulette from RR_START_DEPTH when enabled. */

#ifndef RR_START_DEPTH
#define RR_START_DEPTH 3
#endif

/* The denoiser's auxiliary images (albedo and normal AOVs), recorded as Open Image Denoise
 * asks: at the first vertex whose BSDF is not a delta. The path follows delta bounces (smooth
 * dielectric reflection and refraction, smooth conductors, darts' metal with roughness 0, and
 * in kernels/volpath.cl transparent null boundaries) with the sample it draws anyway, so a
 * dielectric's albedo is the Fresnel blend of the reflected and transmitted ones in the mean,
 * and multiplies `tint` by each delta bounce's colour: the dielectric's reflectance or
 * transmittance tint (not the (n_i / n_t)^2 radiance scale), the conductor's tint times its
 * Fresnel reflectance, darts' metal's colour, the transparent surface's colour. At the
 * recording vertex: albedo = clamp(tint * the material's albedo, 0, 1) (aov_albedo_of), normal =
 * its shading normal facing the ray that hit it, world space; a real collision in a medium
 * (volpath: scattering or absorption) records tint * sigma_s / sigma_t and the direction back
 * along the ray (as Cycles does). A path that ends at a delta vertex keeps that vertex's values (albedo tint * 1 for a
 * dielectric, tint * its reflectance for the mirrors); a ray that escapes records
 * clamp(tint * background) and keeps the last delta vertex's normal (0 when the camera ray
 * itself escapes). PATH_AOVS is defined only when an AOV is asked for: without it the
 * integrators compile as if there were no AOVs. */
#if defined(AOV_ALBEDO) || defined(AOV_NORMAL)
#define PATH_AOVS
#endif

typedef struct PathAovs {
    float3 albedo;
    float3 normal;
#ifdef PATH_AOVS
    float3 tint; /* the delta bounces' colours since the camera */
    bool done;   /* recorded at a non-delta vertex, or at the ray's escape */
#endif
} PathAovs;

inline PathAovs aovs_start(void) {
    PathAovs a;
    a.albedo = (float3)(0.0f);
    a.normal = (float3)(0.0f);
#ifdef PATH_AOVS
    a.tint = (float3)(1.0f);
    a.done = false;
#endif
    return a;
}

#ifdef PATH_AOVS
/* Materials the AOVs look through: the delta BSDFs (material_is_delta counts darts' rough metal
 * too, which is glossy). */
inline bool aov_is_delta(MaterialRef m) {
    return m->type == MAT_DIELECTRIC || m->type == MAT_CONDUCTOR ||
           m->type == MAT_THIN_DIELECTRIC || (m->type == MAT_METAL && m->roughness == 0.0f);
}

/* A material's albedo for the AOV: diffuse, phong and blinn-phong their colour; the rough
 * conductor its tint times its Fresnel reflectance at normal incidence (OIDN: "the
 * reflectivity at normal incidence"); emission its radiance clamped to [0, 1] on the front
 * side, 0 behind; the rough dielectric 1, as the dielectric; the delta materials, where a path
 * ends on one, 1 for the smooth and thin dielectrics and the reflectance at normal incidence for
 * the mirrors. */
inline float3 aov_albedo_of(MaterialRef m, bool front) {
    switch (m->type) {
    case MAT_ROUGH_CONDUCTOR:
    case MAT_CONDUCTOR: return conductor_reflectance(m, 1.0f);
    case MAT_EMISSION: return front ? V3(m->color) : (float3)(0.0f);
    case MAT_DIELECTRIC:
    case MAT_ROUGH_DIELECTRIC:
    case MAT_THIN_DIELECTRIC: return (float3)(1.0f);
    default: return V3(m->color);
    }
}

/* A surface vertex of a path whose AOVs are not recorded yet: record its values (final unless
 * the material is a delta, whose values stand only if the path ends there). */
inline void aov_surface(PathAovs* a, MaterialRef m, Surface sf, float3 wo_world) {
    if (a->done) return;
    bool front = dot(sf.ng, wo_world) > 0.0f;
    a->albedo = clamp(a->tint * aov_albedo_of(m, front), 0.0f, 1.0f);
    a->normal = dot(sf.ns, wo_world) >= 0.0f ? sf.ns : -sf.ns;
    a->done = !aov_is_delta(m);
}

/* A delta bounce the path takes (bs sampled from m at wo): its colour joins the tint. */
inline void aov_bounce(PathAovs* a, MaterialRef m, float3 wo, const BsdfSample* bs) {
    if (a->done) return;
    if (m->type == MAT_DIELECTRIC || m->type == MAT_THIN_DIELECTRIC) {
        a->tint *= bs->wi.z * wo.z > 0.0f ? V3(m->color) : V3(m->color2);
    } else {
        a->tint *= bs->weight;
    }
}

/* The ray escaped: the background, seen through the delta bounces. */
inline void aov_escape(PathAovs* a, float3 background) {
    if (a->done) return;
    a->albedo = clamp(a->tint * background, 0.0f, 1.0f);
    a->done = true;
}
#endif

/* A path between vertices: everything the next step needs. */
typedef struct PathState {
    Ray ray;
    float3 radiance;
    float3 throughput;
    float3 prev_p;
    float bsdf_pdf_prev;
    int depth;
    bool specular_bounce; /* camera rays count emission fully */
    bool alive;
    Rng rng;
    PathAovs aovs;
#ifdef INTEGRATOR_MIXTURE
    float strategy_weight; /* emission the last bounce found: 2 if its vertex picked BSDF
                              sampling, 0 if light sampling, 1 after a delta bounce */
#endif
#ifdef HAS_TEX_LIGHT_PATH
    int ray_kind; /* the bounce that made the ray (bounce_ray_kind); 0 for the camera ray */
    uint counts;  /* the bounces by kind (kernels/geometry.cl COUNT_*) */
#endif
} PathState;

#ifdef HAS_TEX_LIGHT_PATH
#define PATH_RAY_KIND(st) ((st)->ray_kind)
#define PATH_COUNTS(st) ((st)->counts)
/* The kind of the ray that a bounce off leaf material m makes (Cycles' path flags for its
 * closure's label): a delta lobe glossy and singular, the diffuse material diffuse, every
 * other lobe glossy; reflected or transmitted by the side of the surface it leaves on. */
inline int bounce_ray_kind(MaterialRef m, bool delta, bool transmitted) {
    int kind = delta ? RAY_GLOSSY | RAY_SINGULAR
                     : m->type == MAT_DIFFUSE ? RAY_DIFFUSE : RAY_GLOSSY;
    return kind | (transmitted ? RAY_TRANSMIT : RAY_REFLECT);
}

/* The bounce counts after a bounce of kind `kind` (bounce_ray_kind), as Cycles counts. */
inline uint counts_after(uint counts, int kind) {
    return count_add(counts, (kind & RAY_TRANSMIT)  ? COUNT_TRANSMISSION
                             : (kind & RAY_DIFFUSE) ? COUNT_DIFFUSE
                                                    : COUNT_GLOSSY);
}
#else
#define PATH_RAY_KIND(st) 0
#define PATH_COUNTS(st) 0u
#endif

/* The weight of emission that the path's last bounce found, for its vertex's strategy. */
inline float strategy_weight(const PathState* st) {
#ifdef INTEGRATOR_MIXTURE
    return st->strategy_weight;
#else
    return 1.0f;
#endif
}

/* The next-event estimate of a step: added to the radiance if the shadow ray is unoccluded. */
typedef struct ShadowQuery {
    Ray ray;
    float max_t;
    float3 contribution;
    bool pending;
} ShadowQuery;

inline PathState path_start(Ray ray, Rng rng) {
    PathState st;
    st.ray = ray;
    st.radiance = (float3)(0.0f);
    st.throughput = (float3)(1.0f);
    st.prev_p = ray.origin;
    st.bsdf_pdf_prev = 0.0f;
    st.depth = 0;
    st.specular_bounce = true;
    st.alive = true;
    st.rng = rng;
    st.aovs = aovs_start();
#ifdef INTEGRATOR_MIXTURE
    st.strategy_weight = 1.0f;
#endif
#ifdef HAS_TEX_LIGHT_PATH
    st.ray_kind = 0;
    st.counts = 0u;
#endif
    return st;
}

#ifdef HAS_NORMAL_MAPS
/* Normal and bump maps (pyrt/materials.py): the material's perturbed shading normal, which
 * replaces sf->ns in the BSDF frame only (sf->ng still decides sides and ray offsets). */

/* Input `slot` (PERTURB_SLOT_*) of the map at sf: its texture's gray, else the constant. */
inline float perturb_input(const SceneData* scene, MaterialRef mat, int slot, float fallback,
                           const Surface* sf) {
    int root = mat->perturb_texture[slot];
    return root >= 0 ? texture_gray(texture_eval(scene, root, sf)) : fallback;
}

/* A normal n (on the viewer's side of ng, both unit, wo toward the viewer) whose mirror
 * reflection of wo is not below the surface, by the idea of Cycles' ensure_valid_reflection:
 * the mirror direction r = 2 (n.wo) n - wo must rise at least c = min(0.9 ng.wo, 0.01) above
 * the geometric surface. Where it does not, r is replaced by the direction r' closest to it
 * that does, r' = c ng + sqrt(1 - c^2) t (t the unit direction of r's part along the
 * surface), and n by the half vector of wo and r', normalize(wo + r'): the normal that
 * mirrors wo into r'. A normal that already passes is returned as it is. */
inline float3 valid_reflection_normal(float3 n, float3 ng, float3 wo) {
    float c = fmin(0.9f * dot(ng, wo), 0.01f);
    float3 r = 2.0f * dot(n, wo) * n - wo;
    float up = dot(r, ng);
    if (up >= c) return n;
    float3 along = r - up * ng;
    float len = length(along);
    if (!(len > 0.0f)) return ng; /* r straight down (n along the surface, wo = ng) */
    float3 r_valid = c * ng + sqrt(fmax(1.0f - c * c, 0.0f)) * (along / len);
    float3 h = wo + r_valid;
    float h_len = length(h);
    return h_len > 0.0f ? h / h_len : ng;
}

/* Blender's Normal Map node in tangent space: the color c gives m = 2 c - 1 in the frame of the
 * shading normal n (the front side's), the tangent t (dP/du made orthogonal to n, where the uvs
 * give one; kernels/scene.cl has the fallbacks) and the bitangent b = sign n x t, sign the side
 * of dP/dv (MikkTSpace's bitangent sign): n_map = normalize(m.x t + m.y b + m.z n); with the
 * strength s = max(strength, 0), n' = normalize(n + s (n_map - n)) (Cycles' svm_node_normal_map;
 * s = 1 is n_map itself). A zero vector leaves n as it is. */
inline float3 normal_map_normal(const SceneData* scene, MaterialRef mat, const Surface* sf,
                                float3 n) {
    int root = mat->perturb_texture[PERTURB_SLOT_MAP];
    float3 c = root >= 0 ? texture_eval(scene, root, sf)
                         : (float3)(mat->perturb_params[0], mat->perturb_params[1],
                                    mat->perturb_params[2]);
    float3 m = 2.0f * c - 1.0f;
    Frame f = frame_from_normal_tangent(n, sf->dpdu);
    float3 b = dot(f.b, sf->dpdv) < 0.0f ? -f.b : f.b;
    float3 mapped = m.x * f.t + m.y * b + m.z * n;
    float len = length(mapped);
    if (!(len > 0.0f)) return n;
    mapped /= len;
    float s =
        fmax(perturb_input(scene, mat, PERTURB_SLOT_STRENGTH, mat->perturb_params[3], sf), 0.0f);
    if (s == 1.0f) return mapped;
    float3 blend = n + s * (mapped - n);
    float blend_len = length(blend);
    return blend_len > 0.0f ? blend / blend_len : n;
}

/* The bump step: central differences over +-BUMP_STEP in the uvs (along +-BUMP_STEP dP/du and
 * dP/dv on the surface). 2^-10: small against a texture's features in uv units, large against
 * the float rounding of uvs near 1 (an error of ~6e-8 / 2^-10 ~ 6e-5 of the height's scale). */
#define BUMP_STEP 0x1p-10f

/* The height at sf moved by BUMP_STEP along tangent a (the uvs by duv where they follow). */
inline float bump_height(const SceneData* scene, int root, const Surface* sf, float3 a,
                         float2 duv) {
    Surface moved = *sf;
    moved.p = sf->p + BUMP_STEP * a;
    if (sf->uv_tangents) moved.uv = sf->uv + BUMP_STEP * duv;
    return texture_gray(texture_eval(scene, root, &moved));
}

/* Blender's Bump node (Cycles' svm_node_set_bump) with the surface's tangents for its screen
 * space differentials: with a1 = dP/du, a2 = dP/dv, the heights' differences along them
 * d1, d2 (central: H(+) - H(-) over 2 BUMP_STEP), Rx = a2 x n, Ry = n x a1 and det = a1.Rx,
 * g = (d1 Rx + d2 Ry) / (2 BUMP_STEP det) is the height's gradient along the surface
 * (g.a1 = dH/du, g.a2 = dH/dv, g.n = 0), and with d the distance (negated by invert) and
 * s = max(strength, 0): n_bump = normalize(n - d g), n' = normalize(s n_bump + (1 - s) n).
 * n is the normal on the viewer's side, as Cycles' N: a height rises toward the side that
 * sees it. The difference quotient is exact for a height linear along the surface and else
 * off by H''' BUMP_STEP^2 / 6 (derivatives per uv unit); a height image with linear
 * interpolation gives the slope of the 2 BUMP_STEP secant. */
inline float3 bump_map_normal(const SceneData* scene, MaterialRef mat, const Surface* sf,
                              float3 n) {
    int root = mat->perturb_texture[PERTURB_SLOT_MAP];
    float3 a1 = sf->dpdu, a2 = sf->dpdv;
    float d1 = bump_height(scene, root, sf, a1, (float2)(1.0f, 0.0f)) -
               bump_height(scene, root, sf, -a1, (float2)(-1.0f, 0.0f));
    float d2 = bump_height(scene, root, sf, a2, (float2)(0.0f, 1.0f)) -
               bump_height(scene, root, sf, -a2, (float2)(0.0f, -1.0f));
    float3 rx = cross(a2, n), ry = cross(n, a1);
    float det = dot(a1, rx);
    if (!(fabs(det) > 0.0f)) return n;
    float3 g = (d1 * rx + d2 * ry) * (0.5f / (BUMP_STEP * det));
    float d = mat->perturb_params[5] *
              perturb_input(scene, mat, PERTURB_SLOT_DISTANCE, mat->perturb_params[4], sf);
    float s =
        fmax(perturb_input(scene, mat, PERTURB_SLOT_STRENGTH, mat->perturb_params[3], sf), 0.0f);
    float3 bumped = n - d * g;
    float len = length(bumped);
    if (!(len > 0.0f)) return n;
    float3 blend = s * (bumped / len) + (1.0f - s) * n;
    float blend_len = length(blend);
    return blend_len > 0.0f ? blend / blend_len : n;
}

/* The shading normal of material mat at sf seen from wo_world, on sf->ns's side (the front).
 * The normal map works in the front side's frame (Cycles maps in the frame of the unflipped
 * normal, then flips), the bump map on the viewer's side; either result then goes through
 * valid_reflection_normal on the viewer's side. */
inline float3 perturbed_normal(const SceneData* scene, MaterialRef mat, const Surface* sf,
                               float3 wo_world) {
    if (mat->perturb == PERTURB_NONE) return sf->ns;
    float side = dot(sf->ng, wo_world) < 0.0f ? -1.0f : 1.0f;
    float3 n_view; /* the perturbed normal on the viewer's side */
    if (mat->perturb == PERTURB_NORMAL_MAP) {
        n_view = side * normal_map_normal(scene, mat, sf, sf->ns);
    } else {
        n_view = bump_map_normal(scene, mat, sf, side * sf->ns);
    }
    return side * valid_reflection_normal(n_view, side * sf->ng, wo_world);
}
#endif

/* The shading frame at a surface vertex. Opaque materials are two-sided, so for them the frame
 * and the normals ns, ng face the viewer (wo_world). With normal and bump maps, the material's
 * perturbed normal (perturbed_normal) is the shading normal. */
inline Frame shading_frame(const SceneData* scene, MaterialRef mat, const Surface* sf,
                           float3 wo_world, float3* ns, float3* ng) {
#ifdef HAS_NORMAL_MAPS
    *ns = perturbed_normal(scene, mat, sf, wo_world);
#else
    *ns = sf->ns;
#endif
    *ng = sf->ng;
    if (material_is_two_sided(mat) && dot(*ng, wo_world) < 0.0f) {
        *ns = -*ns;
        *ng = -*ng;
    }
#ifdef HAS_ANISOTROPY
    if (mat->alpha_u == mat->alpha_v) return frame_from_normal(*ns);
    Frame frame = frame_from_normal_tangent(*ns, sf->dpdu);
    if (mat->tangent_rotation != 0.0f) { /* Blender's Rotation: the tangent turns about n */
        float c = cos(mat->tangent_rotation), s = sin(mat->tangent_rotation);
        float3 t = c * frame.t + s * frame.b;
        frame.b = cross(frame.n, t);
        frame.t = t;
    }
    return frame;
#else
    return frame_from_normal(*ns);
#endif
}

/* One path vertex, given the closest hit of st->ray (found or not): emission, the next-event
 * estimate (returned as a shadow query, so that a caller can trace the shadow rays of many
 * paths together), and the BSDF sample that continues the path (or ends it). Where a caller
 * computed them for many paths at once (kernels/accumulate.cl), `surface` is surface_at's
 * result for the hit and `drawn` the vertex's two draws from st->rng (light sample, then BSDF
 * sample); else NULL. */
inline void path_step_given(const SceneData* scene, PathState* st, bool found, Hit hit,
                            const Surface* surface, const float4* drawn, ShadowQuery* shadow) {
    shadow->pending = false;
    Ray ray = st->ray;
    if (!found) {
        float3 background = background_radiance(scene, ray.dir, st->depth, PATH_RAY_KIND(st), PATH_COUNTS(st));
#ifdef PATH_AOVS
#ifdef HAS_ENVMAP
        { /* the albedo AOV sees the map's radiance too */
            float unused_pdf;
            aov_escape(&st->aovs, background + envmap_radiance_pdf(scene, ray.dir, &unused_pdf));
        }
#else
        aov_escape(&st->aovs, background);
#endif
#endif
        st->radiance += st->throughput * background;
#ifdef HAS_LIGHT_SUN
        st->radiance += st->throughput * strategy_weight(st) *
                        sun_radiance(scene, ray.dir, st->specular_bounce, st->bsdf_pdf_prev);
#endif
#ifdef HAS_ENVMAP
        st->radiance += st->throughput * strategy_weight(st) *
                        environment_radiance(scene, ray.dir, st->specular_bounce, st->bsdf_pdf_prev);
#endif
        st->alive = false;
        return;
    }
    Surface sf = surface ? *surface : surface_at(scene, ray, hit);
#ifdef HAS_TEX_LIGHT_PATH
    sf.path_depth = st->depth;
    sf.ray_kind = st->ray_kind;
    sf.path_counts = st->counts;
#endif
    int leaf = sf.material;
    float3 wo_world = -ray.dir;
    /* The vertex's two draws (light sample, then BSDF sample); drawn before anything needs
     * them, which changes no value: each draw is a function of its dimension alone. */
    float4 u_light = drawn ? drawn[0] : rng_next4(&st->rng);
    float4 u_bsdf = drawn ? drawn[1] : rng_next4(&st->rng);
    if (drawn) st->rng.dimension += 2u;
    float leaf_weight = 1.0f; /* a composite's leaf: its weight over its probability */
#ifdef HAS_MAT_COMPOSITE
    if (material_is_composite(&scene->materials[leaf])) { /* picked with u_bsdf.w, rescaled
                                                             for the roulette */
        float u_pick = u_bsdf.w;
        leaf = resolve_material(scene, &sf, dot(sf.ns, wo_world), dot(sf.ng, wo_world) > 0.0f,
                                &u_pick, &leaf_weight);
        u_bsdf.w = u_pick;
    }
#endif
#ifdef HAS_TEXTURES
    /* the leaf with its textured fields' values at this point, for everything below */
    const Material shaded = textured_material(scene, leaf, &sf);
    MaterialRef mat = &shaded;
#else
    MaterialRef mat = &scene->materials[leaf];
#endif

#ifdef PATH_AOVS
    st->aovs.tint *= leaf_weight;
    aov_surface(&st->aovs, mat, sf, wo_world);
#endif

    /* Emission from the front side of an area light. */
    if (sf.light >= 0 && dot(sf.ng, wo_world) > 0.0f) {
        __global const Light* l = &scene->lights[sf.light];
        /* the point hit sends its light back along the ray: -ray.dir = wo_world */
        float3 le = light_radiance_at(scene, l, &sf) * emission_scale(l, wo_world);
#if defined(INTEGRATOR_MATS)
        float w = 1.0f;
#elif defined(INTEGRATOR_NEE)
        float w = st->specular_bounce ? 1.0f : 0.0f;
#else
        float w = 1.0f;
        if (!st->specular_bounce) {
            float light_pdf = l->pmf * primitive_light_pdf(scene, l, st->prev_p, sf.p, sf.ng);
            w = mis_weight(st->bsdf_pdf_prev, light_pdf);
        }
#endif
        st->radiance += st->throughput * le * (w * strategy_weight(st));
    }
    if (mat->type == MAT_EMISSION || st->depth >= MAX_BOUNCES) {
        st->alive = false;
        return;
    }
    st->throughput *= leaf_weight; /* after the emission, which is the surface's, not the leaf's */

    float3 ns, ng;
    Frame frame = shading_frame(scene, mat, &sf, wo_world, &ns, &ng);
    float3 wo = to_local(frame, wo_world);
    bool delta_material = material_is_delta(mat);

#ifdef INTEGRATOR_MIXTURE
    /* One-sample MIS (darts' path tracer mixture): this vertex uses light sampling or BSDF
     * sampling, each with probability 1/2 (picked with u_bsdf.w, rescaled for the roulette),
     * and what the strategy finds is weighted by 2 x the balance heuristic: f L / the mean of
     * the two pdfs. The BSDF sample continues the path either way. */
    bool light_picked = u_bsdf.w < 0.5f;
    u_bsdf.w = fmin(light_picked ? 2.0f * u_bsdf.w : 2.0f * u_bsdf.w - 1.0f, 0x1.fffffep-1f);
#else
    const bool light_picked = true;
#endif

    /* Next-event estimation. */
    if (!delta_material && light_picked) {
        LightSample ls;
        /* Sample from the shadow ray's origin: sampled from sf.p but tested from the offset
         * point, rays near a sphere light's silhouette hit the sphere early (0.1-0.5% dark). */
        float3 p_front = offset_origin(sf.p, ng, ng);
        if (sample_light(scene, p_front, u_light, st->depth, PATH_COUNTS(st), &ls)) {
#if defined(INTEGRATOR_MATS)
            bool use = ls.delta;
#else
            bool use = true;
#endif
            float3 wi = to_local(frame, ls.wi);
            /* a direction must be on the same side of the geometric and shading normals */
            bool consistent = dot(ls.wi, ng) * wi.z > 0.0f;
            if (use && consistent) {
                float3 f = bsdf_eval(mat, wo, wi);
                if (!is_black(f)) {
                    float3 o = dot(ls.wi, ng) >= 0.0f ? p_front : offset_origin(sf.p, ng, ls.wi);
#if defined(INTEGRATOR_MIS)
                    float w = ls.delta ? 1.0f : mis_weight(ls.pdf, bsdf_pdf(mat, wo, wi));
#else
                    float w = 1.0f;
#endif
                    shadow->ray.origin = o;
                    shadow->ray.dir = ls.wi;
                    shadow->max_t = isinf(ls.dist) ? INF_F : ls.dist * (1.0f - 1e-4f);
#ifdef INTEGRATOR_MIXTURE
                    w *= 2.0f;
#endif
                    shadow->contribution = st->throughput * f * ls.li * (w / ls.pdf);
                    shadow->pending = true;
                }
            }
        }
    }

    /* Continue the path by sampling the BSDF. */
    st->alive = false;
    BsdfSample bs;
    if (!bsdf_sample(mat, wo, u_bsdf, &bs)) return;
    float3 wi_world = to_world(frame, bs.wi);
    if (dot(wi_world, ng) * bs.wi.z <= 0.0f && !material_transmits(mat)) return;
#ifdef PATH_AOVS
    aov_bounce(&st->aovs, mat, wo, &bs);
#endif
    st->throughput *= bs.weight;
    st->specular_bounce = bs.delta != 0;
    st->bsdf_pdf_prev = bs.pdf;
    st->prev_p = sf.p;
#ifdef INTEGRATOR_MIXTURE
    st->strategy_weight = st->specular_bounce ? 1.0f : (light_picked ? 0.0f : 2.0f);
#endif
#ifdef HAS_TEX_LIGHT_PATH
    st->ray_kind = bounce_ray_kind(mat, st->specular_bounce,
                                   dot(wi_world, sf.ng) * dot(wo_world, sf.ng) < 0.0f);
    st->counts = counts_after(st->counts, st->ray_kind);
#endif

#ifdef RUSSIAN_ROULETTE
    if (st->depth + 1 >= RR_START_DEPTH) {
        float q = fmin(max_component(st->throughput), 0.95f);
        if (u_bsdf.w >= q) return;
        st->throughput /= q;
    }
#endif
    if (is_black(st->throughput)) return;
    st->ray.origin = offset_origin(sf.p, sf.ng, wi_world);
    st->ray.dir = wi_world;
    st->depth += 1;
    st->alive = true;
}

inline void path_step(const SceneData* scene, PathState* st, bool found, Hit hit,
                      ShadowQuery* shadow) {
    path_step_given(scene, st, found, hit, NULL, NULL, shadow);
}

/* A path vertex given the closest hit of its ray, with its shadow ray traced on its own. */
inline void path_vertex(const SceneData* scene, PathState* st, bool found, Hit hit) {
    ShadowQuery shadow;
    path_step(scene, st, found, hit, &shadow);
    if (shadow.pending && visible(scene, shadow.ray, shadow.max_t)) {
        st->radiance += shadow.contribution;
    }
}

/* The rest of a path, ray by ray. */
inline void continue_path(const SceneData* scene, PathState* st) {
    while (st->alive) {
        Hit hit;
        bool found = intersect_scene(scene, st->ray, INF_F, false, &hit);
        path_vertex(scene, st, found, hit);
    }
}

/* One path, ray by ray. */
inline float3 trace_path(const SceneData* scene, Ray ray, Rng* rng, PathAovs* aovs) {
    PathState st = path_start(ray, *rng);
    continue_path(scene, &st);
    *rng = st.rng;
    *aovs = st.aovs;
    return st.radiance;
}
