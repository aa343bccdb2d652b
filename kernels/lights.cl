/* Light sampling and emission. pyrt/lights.py builds the light array and the alias table that
 * picks a light in proportion to its power in O(1). Physics as in shared/scene-format.md:
 * point lights have intensity power / (4 pi); spot lights add Blender's smoothstep falloff;
 * the sun gives irradiance E, spread as radiance E / (pi sin^2 a) over a cone of half-angle a.
 * Point and spot lights with a radius are emissive spheres, so BSDF rays can hit them. */

typedef struct LightSample {
    float3 wi;    /* world direction towards the light */
    float dist;   /* distance to the sampled point (INF for the sun) */
    float3 li;    /* incident radiance (delta lights: irradiance-like I / d^2 or E) */
    float pdf;    /* solid-angle pdf including the selection probability; pmf for deltas */
    int delta;
} LightSample;

inline int pick_light(const SceneData* scene, float2 u) {
    int n = scene->light_count;
    int i = min((int)(u.x * (float)n), n - 1);
    return u.y < scene->alias_probability[i] ? i : scene->alias_index[i];
}

/* Blender's spot falloff of the emission direction (unit) about the spot axis. */
inline float spot_falloff(__global const Light* l, float3 emit_dir) {
    float cos_t = dot(emit_dir, V3(l->direction));
    if (cos_t <= l->cos_cutoff) return 0.0f;
    float t = cos_t - l->cos_cutoff;
    if (t >= l->blur_width) return 1.0f;
    float x = t / l->blur_width;
    return x * x * (3.0f - 2.0f * x);
}

/* Radiance scale of an emitting primitive towards a reference point (1 except for spots). */
inline float emission_scale(__global const Light* l, float3 center, float3 ref) {
#ifdef HAS_LIGHT_SPOT
    if (l->type == LIGHT_SPOT) return spot_falloff(l, normalize(ref - center));
#endif
    return 1.0f;
}

/* Solid-angle pdf, without the selection pmf, of sampling the point `hit` on the light's
 * primitive from `ref`. Spheres seen from outside are sampled by the cone they subtend;
 * everything else by area. */
inline float primitive_light_pdf(const SceneData* scene, __global const Light* l, float3 ref,
                                 float3 hit, float3 hit_normal) {
    float3 to = hit - ref;
    float d2 = dot(to, to);
    float cos_l = fabs(dot(hit_normal, to)) / sqrt(d2);
    float area;
    if (l->type == LIGHT_TRIANGLE) {
        __global const Triangle* tri = &scene->triangles[l->primitive];
        float3 p0 = vertex_position(scene, tri->v[0]);
        area = 0.5f * length(cross(vertex_position(scene, tri->v[1]) - p0, vertex_position(scene, tri->v[2]) - p0));
    } else {
        __global const Shape* s = &scene->shapes[l->primitive];
        if (s->type == SHAPE_SPHERE) {
            float3 c = V3(s->center);
            float3 rc = c - ref;
            float dc2 = dot(rc, rc);
            float r2 = s->radius * s->radius;
            if (dc2 > r2) return uniform_cone_pdf(one_minus_cos_from_sin2(r2 / dc2));
        }
        area = s->area;
    }
    return cos_l > 0.0f ? d2 / (area * cos_l) : 0.0f;
}

/* Sample a point on an emitting shape or triangle as seen from ref. */
inline bool sample_primitive_light(const SceneData* scene, __global const Light* l, float3 ref,
                                   float2 u, LightSample* ls) {
    float3 p, n;
    float area;
    float3 center;
    if (l->type == LIGHT_TRIANGLE) {
        __global const Triangle* tri = &scene->triangles[l->primitive];
        float3 p0 = vertex_position(scene, tri->v[0]);
        float3 p1 = vertex_position(scene, tri->v[1]);
        float3 p2 = vertex_position(scene, tri->v[2]);
        float2 b = sample_uniform_triangle(u);
        p = (1.0f - b.x - b.y) * p0 + b.x * p1 + b.y * p2;
        float3 c = cross(p1 - p0, p2 - p0);
        area = 0.5f * length(c);
        n = normalize(c);
        center = p;
    } else {
        __global const Shape* s = &scene->shapes[l->primitive];
        center = V3(s->center);
        if (s->type == SHAPE_SPHERE) {
            float3 rc = center - ref;
            float dc2 = dot(rc, rc);
            float r2 = s->radius * s->radius;
            if (dc2 <= r2) return false; /* inside: the one-sided sphere emits outwards only */
            float dc = sqrt(dc2);
            float omc = one_minus_cos_from_sin2(r2 / dc2);
            Frame f = frame_from_normal(rc / dc);
            float3 cone_dir = sample_uniform_cone(u, omc);
            float3 wi = to_world(f, cone_dir);
            /* distance to the near side of the sphere along wi */
            float cos_t = cone_dir.z;
            float sin2_t = fmax(0.0f, 1.0f - cos_t * cos_t);
            float dist = dc * cos_t - safe_sqrt(r2 - dc2 * sin2_t);
            dist = fmax(dist, 0.0f);
            ls->wi = wi;
            ls->dist = dist;
            ls->pdf = uniform_cone_pdf(omc);
            ls->li = V3(l->radiance) * emission_scale(l, center, ref);
            ls->delta = 0;
            return ls->pdf > 0.0f;
        }
        if (s->type == SHAPE_QUAD) {
            p = center + (u.x - 0.5f) * V3(s->axis_u) + (u.y - 0.5f) * V3(s->axis_v);
        } else {
            float2 d = sample_concentric_disk(u);
            p = center + d.x * V3(s->axis_u) + d.y * V3(s->axis_v);
        }
        n = V3(s->normal);
        area = s->area;
    }
    float3 to = p - ref;
    float d2 = dot(to, to);
    if (!(d2 > 0.0f)) return false;
    float dist = sqrt(d2);
    float3 wi = to / dist;
    float cos_l = -dot(n, wi);
    if (cos_l <= 0.0f) return false; /* one-sided emission: ref is behind the light */
    ls->wi = wi;
    ls->dist = dist;
    ls->pdf = d2 / (area * cos_l);
    ls->li = V3(l->radiance) * emission_scale(l, center, ref);
    ls->delta = 0;
    return isfinite(ls->pdf) && ls->pdf > 0.0f;
}

/* Pick a light in proportion to power and sample it from the shading point ref. */
inline bool sample_light(const SceneData* scene, float3 ref, float4 u, LightSample* ls) {
    if (scene->light_count == 0) return false;
    __global const Light* l = &scene->lights[pick_light(scene, u.xy)];
    bool ok = false;
    if (l->primitive >= 0) {
        ok = sample_primitive_light(scene, l, ref, u.zw, ls);
    }
#if defined(HAS_LIGHT_POINT) || defined(HAS_LIGHT_SPOT)
    else if (l->type == LIGHT_POINT || l->type == LIGHT_SPOT) {
        float3 to = V3(l->position) - ref;
        float d2 = dot(to, to);
        if (!(d2 > 0.0f)) return false;
        float dist = sqrt(d2);
        ls->wi = to / dist;
        ls->dist = dist;
        float scale = 1.0f;
#ifdef HAS_LIGHT_SPOT
        if (l->type == LIGHT_SPOT) scale = spot_falloff(l, -ls->wi);
#endif
        ls->li = V3(l->radiance) * (scale / d2);
        ls->pdf = 1.0f;
        ls->delta = 1;
        ok = scale > 0.0f;
    }
#endif
#ifdef HAS_LIGHT_SUN
    else if (l->type == LIGHT_SUN) {
        float3 to_sun = -V3(l->direction);
        ls->dist = INF_F;
        if (l->one_minus_cos_angle <= 0.0f) {
            ls->wi = to_sun;
            ls->li = V3(l->radiance);
            ls->pdf = 1.0f;
            ls->delta = 1;
        } else {
            Frame f = frame_from_normal(to_sun);
            ls->wi = to_world(f, sample_uniform_cone(u.zw, l->one_minus_cos_angle));
            ls->li = V3(l->radiance);
            ls->pdf = uniform_cone_pdf(l->one_minus_cos_angle);
            ls->delta = 0;
        }
        ok = true;
    }
#endif
    ls->pdf *= l->pmf;
    return ok && ls->pdf > 0.0f;
}

/* Radiance of extended suns seen by a ray that left the scene, with the solid-angle pdf with
 * which light sampling would have produced that direction (for MIS). */
inline float3 sun_radiance(const SceneData* scene, float3 dir, float* light_pdf) {
    float3 total = (float3)(0.0f);
    *light_pdf = 0.0f;
#ifdef HAS_LIGHT_SUN
    for (int i = 0; i < scene->light_count; ++i) {
        __global const Light* l = &scene->lights[i];
        if (l->type != LIGHT_SUN || l->one_minus_cos_angle <= 0.0f) continue;
        if (1.0f - dot(dir, -V3(l->direction)) <= l->one_minus_cos_angle) {
            total += V3(l->radiance);
            *light_pdf += l->pmf * uniform_cone_pdf(l->one_minus_cos_angle);
        }
    }
#endif
    return total;
}

/* For tests: light samples from a batch of reference points. */
__kernel void light_sample_batch(SCENE_ARGS, int count, __global const float* ref_in,
                                 __global const float4* u_in, __global float* wi_out,
                                 __global float* dist_out, __global float* li_out,
                                 __global float* pdf_out) {
    int i = get_global_id(0);
    if (i >= count) return;
    SCENE_INIT;
    float3 ref = vload3(i, ref_in);
    LightSample ls;
    bool ok = sample_light(&scene, ref, u_in[i], &ls);
    vstore3(ok ? ls.wi : (float3)(0.0f), i, wi_out);
    dist_out[i] = ok ? ls.dist : 0.0f;
    vstore3(ok ? ls.li : (float3)(0.0f), i, li_out);
    pdf_out[i] = ok ? ls.pdf : 0.0f;
}
