/* Light sampling and emission. pyrt/lights.py builds the light array and the alias table that
 * picks a light in proportion to its power in O(1). Physics as in shared/scene-format.md:
 * point lights have intensity power / (4 pi); spot lights add Blender's smoothstep falloff;
 * the sun gives irradiance E, spread as radiance E / (pi sin^2 a) over a cone of half-angle a.
 * Point and spot lights with a radius are emissive spheres, so BSDF rays can hit them; a spot
 * sphere's falloff is evaluated per point of the sphere (emission_scale), as in Cycles 4/5.
 *
 * Feature flags (pyrt/flatten.py): HAS_LIGHT_POINT, HAS_LIGHT_SPOT, HAS_LIGHT_SUN (any light of
 * that kind), HAS_LIGHT_AREA (emissive surfaces), HAS_LIGHT_SPHERE (a point or spot light with
 * a radius), HAS_LIGHT_DELTA_POINT (a point or spot light of radius 0). The extended suns come
 * first in the light array, so escaped rays look at the suns only. */

#if defined(HAS_LIGHT_AREA) || defined(HAS_LIGHT_SPHERE)
#define HAS_PRIMITIVE_LIGHTS
#endif

/* Shadow rays towards a point on an extended light stop this far (relative to the magnitude of
 * the point's coordinates) before it: a few float ulps, more than the rounding error of the
 * computed distance, so the light never shadows itself, even from 1e-5 away. */
#define LIGHT_SHADOW_END_EPS 2e-6f

typedef struct LightSample {
    float3 wi;    /* world direction towards the light */
    float dist;   /* length of the shadow ray (INF for the sun) */
    float3 li;    /* incident radiance (delta lights: irradiance-like I / d^2 or E) */
    float pdf;    /* solid-angle pdf including the selection probability; pmf for deltas */
    int delta;
} LightSample;

inline int pick_light(const SceneData* scene, float2 u) {
    int n = scene->light_count;
    /* one light: the same pick, without the table loads that everything after waits on */
    if (n == 1) return 0;
    int i = min((int)(u.x * (float)n), n - 1);
    return u.y < scene->alias_probability[i] ? i : scene->alias_index[i];
}

/* 1 - cos of the angle between unit vectors a and b as |a - b|^2 / 2: free of the cancellation
 * of 1 - dot(a, b), so a sun of 1e-4 degrees or a spot of 0.1 degrees stays exact in float. */
inline float one_minus_cos_between(float3 a, float3 b) {
    float3 d = a - b;
    return 0.5f * dot(d, d);
}

/* Weight of emission that a BSDF-sampled ray found, given the solid-angle pdf with which light
 * sampling would have produced the same direction (selection included). */
inline float emission_weight(bool specular_bounce, float bsdf_pdf, float light_pdf) {
#if defined(INTEGRATOR_MATS)
    return 1.0f;
#elif defined(INTEGRATOR_NEE)
    return specular_bounce ? 1.0f : 0.0f;
#else
    return specular_bounce ? 1.0f : mis_weight(bsdf_pdf, light_pdf);
#endif
}

#ifdef HAS_LIGHT_SPOT
/* Blender's spot falloff of the emission direction (unit) about the spot axis: with
 * t = cos(theta) - cos(cutoff) and s = (1 - cos(cutoff)) blur, 0 for t <= 0, smoothstep(t / s)
 * for t < s, else 1. one_minus_cos_angle holds 1 - cos(cutoff), blur_width s. */
inline float spot_falloff(__global const Light* l, float3 emit_dir) {
    float t = l->one_minus_cos_angle - one_minus_cos_between(emit_dir, V3(l->direction));
    if (t <= 0.0f) return 0.0f;
    if (t >= l->blur_width) return 1.0f;
    float x = t / l->blur_width;
    return x * x * (3.0f - 2.0f * x);
}
#endif

/* Radiance scale of light l emitted along the unit direction emit_dir, from the point of the
 * light that sends it (1 except for spots): the one place the spot falloff is applied, by
 * light sampling, by emission that a ray finds (kernels/path.cl, kernels/volpath.cl) and by
 * the delta spot. A spot of radius r is a sphere whose every point y weights the radiance it
 * sends to x by the falloff of the direction (x - y) / |x - y| (as Cycles 4/5 do), not of the
 * direction from the sphere's centre: a ray from x that meets the sphere at y along the unit
 * direction w has (x - y) / |x - y| = -w exactly, so callers pass -w (the negated sampled
 * direction, or -ray.dir = wo at a hit) and no point of the sphere needs to be computed. */
inline float emission_scale(__global const Light* l, float3 emit_dir) {
#ifdef HAS_LIGHT_SPOT
    if (l->type == LIGHT_SPOT) return spot_falloff(l, emit_dir);
#endif
    return 1.0f;
}

/* The radiance light l sends from its surface point sf (toward sf.wo): an emission color
 * that is a texture evaluated there (pyrt/flatten.py emission_texture), else the constant. */
inline float3 light_radiance_at(const SceneData* scene, __global const Light* l, const Surface* sf) {
#ifdef HAS_TEXTURED_EMISSION
    if (l->emission_texture >= 0) return fmax(texture_eval(scene, l->emission_texture, sf), 0.0f);
#endif
    return V3(l->radiance);
}

#ifdef HAS_TEXTURED_EMISSION
/* The same at the point of light l that light sampling picked from ref: the point at distance
 * dist along wi, with barycentrics b of corners 1 and 2 on a triangle; its surface is what a
 * ray from ref along wi finds there (surface_at), so both strategies see one texture value. */
inline float3 sampled_light_radiance(const SceneData* scene, __global const Light* l, float3 ref,
                                     float3 wi, float dist, float2 b, int depth,
                                     uint counts) {
    if (l->emission_texture < 0) return V3(l->radiance);
    Ray ray;
    ray.origin = ref;
    ray.dir = wi;
    Hit hit;
    hit.t = dist;
    hit.u = b.x;
    hit.v = b.y;
    hit.primitive = l->type == LIGHT_TRIANGLE ? scene->shape_count + l->primitive : l->primitive;
    Surface sf = surface_at(scene, ray, hit);
#ifdef HAS_TEX_LIGHT_PATH
    sf.path_depth = depth; /* the shading vertex's */
    sf.evaluation = LP_EVAL_LIGHT_SAMPLE;
    sf.path_counts = counts; /* the vertex's, as Cycles' emission evaluation */
#endif
    return light_radiance_at(scene, l, &sf);
}
#define SAMPLED_LIGHT_RADIANCE(scene, l, ref, wi, dist, b) \
    sampled_light_radiance(scene, l, ref, wi, dist, b, depth, counts)
#else
#define SAMPLED_LIGHT_RADIANCE(scene, l, ref, wi, dist, b) V3((l)->radiance)
#endif

/* Solid-angle pdf, without the selection pmf, of sampling the point `hit` on the light's
 * primitive from `ref`. Spheres seen from outside are sampled by the cone they subtend;
 * everything else by area. */
inline float primitive_light_pdf(const SceneData* scene, __global const Light* l, float3 ref,
                                 float3 hit, float3 hit_normal) {
#ifdef HAS_PRIMITIVE_LIGHTS
    float3 to = hit - ref;
    float d2 = dot(to, to);
    float cos_l = fabs(dot(hit_normal, to)) / sqrt(d2);
    float area;
#ifdef HAS_TRIANGLES
    if (l->type == LIGHT_TRIANGLE) {
        float3 p0 = triangle_corner(scene, l->primitive, 0);
        area = 0.5f * length(cross(triangle_corner(scene, l->primitive, 1) - p0,
                                   triangle_corner(scene, l->primitive, 2) - p0));
    } else
#endif
    {
        __global const Shape* s = &scene->shapes[l->primitive];
#ifdef HAS_SPHERE
        if (s->type == SHAPE_SPHERE) {
            float3 rc = V3(s->center) - ref;
            float dc2 = dot(rc, rc);
            float r2 = s->radius * s->radius;
            if (dc2 > r2) return uniform_cone_pdf(one_minus_cos_from_sin2(r2 / dc2));
        }
#endif
        area = s->area;
    }
    float pdf = d2 / (area * cos_l);
    return cos_l > 0.0f && isfinite(pdf) ? pdf : 0.0f;
#else
    return 0.0f;
#endif
}

#ifdef HAS_PRIMITIVE_LIGHTS
/* Sample a point on an emitting shape or triangle as seen from ref: spheres by the cone of
 * directions they subtend (ref outside), planar shapes and triangles uniformly by area. */
inline bool sample_primitive_light(const SceneData* scene, __global const Light* l, float3 ref,
                                   float2 u, int depth, uint counts, LightSample* ls) {
    float3 p, n;
    float area;
    float2 b = (float2)(0.0f); /* a triangle's barycentrics of the point */
#ifdef HAS_TRIANGLES
    if (l->type == LIGHT_TRIANGLE) {
        float3 p0 = triangle_corner(scene, l->primitive, 0);
        float3 p1 = triangle_corner(scene, l->primitive, 1);
        float3 p2 = triangle_corner(scene, l->primitive, 2);
        b = sample_uniform_triangle(u);
        p = (1.0f - b.x - b.y) * p0 + b.x * p1 + b.y * p2;
        float3 c = cross(p1 - p0, p2 - p0);
        area = 0.5f * length(c);
        n = normalize(c);
    } else
#endif
    {
        __global const Shape* s = &scene->shapes[l->primitive];
        float3 center = V3(s->center);
#ifdef HAS_SPHERE
        if (s->type == SHAPE_SPHERE) {
            float3 rc = center - ref;
            float dc2 = dot(rc, rc);
            float r = s->radius, r2 = r * r;
            if (!(dc2 > r2)) return false; /* inside: the one-sided sphere emits outwards only */
            float dc = sqrt(dc2);
            float omc = one_minus_cos_from_sin2(r2 / dc2);
            float3 cone_dir = sample_uniform_cone(u, omc);
            float3 wi = to_world(frame_from_normal(rc / dc), cone_dir);
            /* distance to the near side along wi, (dc^2 - r^2) / (dc cos + sqrt(r^2 - dc^2 sin^2)):
             * the root without cancellation, accurate when ref almost touches the sphere */
            float sin2_t = cone_dir.x * cone_dir.x + cone_dir.y * cone_dir.y;
            float dist = (dc - r) * (dc + r) / (dc * cone_dir.z + safe_sqrt(r2 - dc2 * sin2_t));
            float margin = LIGHT_SHADOW_END_EPS * (max_abs_component(center) + r);
            /* the sampled point y = ref + dist wi sends its light to ref along -wi */
            float scale = emission_scale(l, -wi);
            ls->wi = wi;
            ls->dist = fmax(dist - margin, 0.0f);
            ls->pdf = uniform_cone_pdf(omc);
            ls->li = SAMPLED_LIGHT_RADIANCE(scene, l, ref, wi, dist, b) * scale;
            ls->delta = 0;
            /* a point outside a spot's cone sends nothing: no shadow ray for it */
            return scale > 0.0f && ls->pdf > 0.0f && isfinite(ls->pdf) && dist >= 0.0f;
        }
#endif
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
    ls->dist = fmax(dist - LIGHT_SHADOW_END_EPS * max_abs_component(p), 0.0f);
    ls->pdf = d2 / (area * cos_l);
    ls->li = SAMPLED_LIGHT_RADIANCE(scene, l, ref, wi, dist, b) * emission_scale(l, -wi);
    ls->delta = 0;
    return isfinite(ls->pdf) && ls->pdf > 0.0f;
}
#endif

#ifdef HAS_LIGHT_DELTA_POINT
/* A point or spot light of radius 0: a delta direction, inverse square law. */
inline bool sample_point_light(__global const Light* l, float3 ref, LightSample* ls) {
    float3 to = V3(l->position) - ref;
    float d2 = dot(to, to);
    if (!(d2 > 0.0f)) return false;
    float dist = sqrt(d2);
    ls->wi = to / dist;
    ls->dist = dist;
    float scale = emission_scale(l, -ls->wi);
    ls->li = V3(l->radiance) * (scale / d2);
    ls->pdf = 1.0f;
    ls->delta = 1;
    return scale > 0.0f && all_finite(ls->li);
}
#endif

#ifdef HAS_LIGHT_SUN
/* The sun: a delta direction (angle 0) or a uniform cone of directions around it. */
inline bool sample_sun_light(__global const Light* l, float2 u, LightSample* ls) {
    float3 to_sun = -V3(l->direction);
    ls->dist = INF_F;
    ls->li = V3(l->radiance);
    if (l->one_minus_cos_angle <= 0.0f) {
        ls->wi = to_sun;
        ls->pdf = 1.0f;
        ls->delta = 1;
    } else {
        ls->wi = to_world(frame_from_normal(to_sun), sample_uniform_cone(u, l->one_minus_cos_angle));
        ls->pdf = uniform_cone_pdf(l->one_minus_cos_angle);
        ls->delta = 0;
    }
    return true;
}
#endif

#ifdef HAS_ENVMAP
/* ---- the environment map (pyrt/envmap.py) ----------------------------------------------
 * An equirectangular image in Blender's convention, in scene coordinates (Z up), turned by the
 * rotation R of the exporter's Mapping node (identity without one): the map's direction
 * m = R d; a unit map direction m has u = 0.5 - atan2(d.y, d.x) / (2 pi) and v = 0.5 + atan2(d.z, hypot(d.x, d.y))
 * / pi, i.e. v = 1 - theta / pi with theta the polar angle from +Z; v = 0 is the image's bottom
 * row. The record (light ENVMAP_LIGHT, after the suns): `material` is the image, `pad0` the
 * float offset of its data in the texel buffer, `radiance` the strength, `radius` 1 for
 * bilinear lookups (0: closest). The data (pyrt/envmap.py device_data): R's 3 rows (12 floats
 * with padding); a float4 record per texel, row by row: its R, G, B and its density value (the
 * pixel's density over (u, v) for closest lookups, the density at the texel centre for linear
 * ones, bilinear between), so a lookup and its pdf read the same cache lines; then the alias
 * table of the rows (2 floats each: probability, alias; H rows of pixels, or the H + 1 rows of
 * cells between texel centres for linear lookups) and each row's entries (probability, alias
 * column) row by row. The image in the texture table (`material`) gives W and H. */

inline __global const float* envmap_data(const SceneData* scene, __global const Light* l) {
    return (__global const float*)scene->texels + l->pad0;
}

/* The texel records, row by row: float4 (R, G, B, the density value). */
inline __global const float4* envmap_records(const SceneData* scene, __global const Light* l) {
    return (__global const float4*)(envmap_data(scene, l) + 12);
}

/* The alias table of the rows (of pixels or of cells), then each row's entries. */
inline __global const float* envmap_rows(const SceneData* scene, __global const Light* l, int w,
                                         int h) {
    return (__global const float*)(envmap_records(scene, l) + w * h);
}

/* m = R d (to_map) and d = R^T m (from_map): R is orthonormal. */
inline float3 envmap_to_map(const SceneData* scene, __global const Light* l, float3 d) {
    __global const float* r = envmap_data(scene, l);
    return (float3)(r[0] * d.x + r[1] * d.y + r[2] * d.z, r[3] * d.x + r[4] * d.y + r[5] * d.z,
                    r[6] * d.x + r[7] * d.y + r[8] * d.z);
}

inline float3 envmap_from_map(const SceneData* scene, __global const Light* l, float3 m) {
    __global const float* r = envmap_data(scene, l);
    return (float3)(r[0] * m.x + r[3] * m.y + r[6] * m.z, r[1] * m.x + r[4] * m.y + r[7] * m.z,
                    r[2] * m.x + r[5] * m.y + r[8] * m.z);
}

/* The radiance of the map at (u, v): the arithmetic of kernels/textures.cl image_sample on the
 * records, wrapped around in u (the map is periodic in phi) and clamped in v (the poles),
 * closest or bilinear. */
inline float3 envmap_lookup(const SceneData* scene, __global const Light* l, float2 uv) {
    __global const TextureImage* img = &scene->texture_images[l->material];
    __global const float4* rec = envmap_records(scene, l);
    int w = img->width, h = img->height;
    float fx = uv.x * (float)w, fy = uv.y * (float)h;
    float4 c;
    if (l->radius == 0.0f) {
        c = rec[texel_index((int)floor(fy), h, TEX_IMAGE_CLAMP) * w +
                texel_index((int)floor(fx), w, 0)];
    } else {
        fx -= 0.5f;
        fy -= 0.5f;
        float ix = floor(fx), iy = floor(fy);
        float tx = fx - ix, ty = fy - iy;
        int i = (int)ix, j = (int)iy;
        int i0 = texel_index(i, w, 0), i1 = texel_next(i0, i, w, 0);
        int j0 = texel_index(j, h, TEX_IMAGE_CLAMP), j1 = texel_next(j0, j, h, TEX_IMAGE_CLAMP);
        float4 bottom = mix(rec[j0 * w + i0], rec[j0 * w + i1], tx);
        float4 top = mix(rec[j1 * w + i0], rec[j1 * w + i1], tx);
        c = mix(bottom, top, ty);
    }
    return fmax(c.xyz, 0.0f) * V3(l->radiance);
}

/* (u, v) of a unit direction; v = 1 - theta / pi through acos: PoCL's hypot made the
 * equivalent 0.5 + atan2(d.z, hypot(d.x, d.y)) / pi cost a quarter of an envmap render. */
inline float2 envmap_uv(float3 d) {
    float u = 0.5f - atan2_poly(d.y, d.x) * (0.5f * INV_PI);
    float v = 1.0f - acos(clamp(d.z, -1.0f, 1.0f)) * INV_PI;
    return (float2)(u - floor(u), clamp(v, 0.0f, 1.0f));
}

/* The bilinear density in cell (c, r) (columns c and c + 1 mod w, rows r - 1 and r clamped) at
 * (s, t) in [0, 1]^2: the records' density values at its corners. */
inline float envmap_bilinear(__global const float4* rec, int w, int h, int c, int r, float s,
                             float t) {
    int c1 = c + 1 == w ? 0 : c + 1;
    int rb = max(r - 1, 0), rt = min(r, h - 1);
    float bottom = mix(rec[rb * w + c].w, rec[rb * w + c1].w, s);
    float top = mix(rec[rt * w + c].w, rec[rt * w + c1].w, s);
    return mix(bottom, top, t);
}

/* The solid-angle pdf (without the selection pmf) of map direction d, whose map position is uv
 * (a rotation keeps solid angles, so it is also the pdf of the scene direction R^T d): the
 * density over (u, v), and dOmega = 2 pi^2 sin(theta) du dv with sin(theta) = |(d.x, d.y)|.
 * Linear lookups: the density is bilinear between the texel centres (the lookup's own
 * interpolation of luminance x sin(theta) at the texel rows) over cells whose row r lies
 * between texel rows r - 1 and r; closest: constant over each pixel. */
inline float envmap_pdf_uv(const SceneData* scene, __global const Light* l, float3 d, float2 uv) {
    __global const TextureImage* img = &scene->texture_images[l->material];
    __global const float4* rec = envmap_records(scene, l);
    int w = img->width, h = img->height;
    float p;
    if (l->radius != 0.0f) {
        float x = uv.x * (float)w - 0.5f, y = uv.y * (float)h - 0.5f;
        float fx = floor(x), fy = floor(y);
        int c = (int)fx, r = (int)fy + 1;
        float s = x - fx, t = y - fy;
        if (c < 0) c += w;
        c = min(c, w - 1);
        r = clamp(r, 0, h);
        p = envmap_bilinear(rec, w, h, c, r, s, t);
    } else {
        int i = min((int)(uv.x * (float)w), w - 1), j = min((int)(uv.y * (float)h), h - 1);
        p = rec[j * w + i].w;
    }
    float sin_theta = sqrt(d.x * d.x + d.y * d.y); /* d is a unit vector: no overflow */
    return sin_theta > 0.0f ? p / (2.0f * M_PI_F * M_PI_F * sin_theta) : 0.0f;
}

/* t in [0, 1] with density (1 - t) a + t b (a, b >= 0) from the uniform x: the inverse of its
 * CDF, in the form without cancellation. */
inline float linear_sample(float a, float b, float x) {
    if (!(a + b > 0.0f)) return x;
    float t = x * (a + b) / (a + sqrt(fmax(a * a + (b * b - a * a) * x, 0.0f)));
    return clamp(t, 0.0f, 1.0f);
}

/* Cell k of n of an alias table (record: probability, alias) drawn with the uniform x: the
 * cell from x n, kept with its probability or else its alias, by what is left of x n; *x
 * becomes the uniform left over after both choices, in [0, 1). */
inline int alias_draw(__global const float* table, int stride, int n, float* x) {
    float f = *x * (float)n;
    int k = min((int)f, n - 1);
    float y = fmin(f - (float)k, 0x1.fffffep-1f);
    __global const float* cell = table + stride * k;
    float p = cell[0];
    if (y < p) {
        *x = fmin(y / p, 0x1.fffffep-1f);
        return k;
    }
    *x = fmin((y - p) / (1.0f - p), 0x1.fffffep-1f);
    return (int)cell[1];
}

/* The radiance of the map seen along the unit direction d, and (in *pdf) the solid-angle pdf,
 * selection included, with which light sampling gives d: what escaping rays of both
 * integrators (kernels/path.cl environment_radiance, kernels/volpath.cl) weigh against. */
inline float3 envmap_radiance_pdf(const SceneData* scene, float3 d, float* pdf) {
    __global const Light* l = &scene->lights[ENVMAP_LIGHT];
    float3 m = envmap_to_map(scene, l, d);
    float2 uv = envmap_uv(m);
    *pdf = l->pmf * envmap_pdf_uv(scene, l, m, uv);
    return envmap_lookup(scene, l, uv);
}

/* (k + f) / n for cell k of n and f in [0, 1), kept in cell k as envmap_pdf_uv reads a position
 * ((int)(x n)): k + f and the division can round up onto the next cell's edge, where the pdf
 * returned would not be the pdf escaping rays get. */
inline float cell_position(int k, float f, int n) {
    float x = ((float)k + f) / (float)n;
    for (int step = 0; step < 4 && (int)(x * (float)n) > k; ++step) x = nextafter(x, 0.0f);
    return x;
}

/* Sample a direction: a row j by the rows' alias table with u.x, a column i by row j's with u.y,
 * what is left of each draw placing (u, v) uniformly in the pixel (closest) or by the cell's
 * bilinear density (linear: linear_sample in v, then in u given v); then phi = pi (1 - 2 u),
 * theta = pi (1 - v): the map direction m, the scene's R^T m. */
inline bool sample_envmap(const SceneData* scene, __global const Light* l, float2 u,
                          LightSample* ls) {
    __global const TextureImage* img = &scene->texture_images[l->material];
    int w = img->width, h = img->height;
    float dv = u.x, du = u.y;
    float p;
    float2 uv;
    __global const float4* rec = envmap_records(scene, l);
    __global const float* rows = envmap_rows(scene, l, w, h);
    if (l->radius != 0.0f) { /* a cell row, a cell, then (s, t) by the cell's bilinear density */
        int r = alias_draw(rows, 2, h + 1, &dv);
        int c = alias_draw(rows + 2 * (h + 1) + 2 * w * r, 2, w, &du);
        int c1 = c + 1 == w ? 0 : c + 1;
        int rb = max(r - 1, 0), rt = min(r, h - 1);
        float f00 = rec[rb * w + c].w, f10 = rec[rb * w + c1].w;
        float f01 = rec[rt * w + c].w, f11 = rec[rt * w + c1].w;
        float t = linear_sample(f00 + f10, f01 + f11, dv);
        float s = linear_sample(mix(f00, f01, t), mix(f10, f11, t), du);
        p = mix(mix(f00, f10, s), mix(f01, f11, s), t);
        float v0 = r == 0 ? 0.0f : ((float)r - 0.5f) / (float)h;
        float v1 = r == h ? 1.0f : ((float)r + 0.5f) / (float)h;
        float uu = ((float)c + 0.5f + s) / (float)w;
        uv = (float2)(uu >= 1.0f ? uu - 1.0f : uu, mix(v0, v1, t));
    } else {
        int j = alias_draw(rows, 2, h, &dv);
        int i = alias_draw(rows + 2 * h + 2 * w * j, 2, w, &du);
        p = rec[j * w + i].w;
        uv = (float2)(cell_position(i, du, w), cell_position(j, dv, h));
    }
    if (!(p > 0.0f)) return false;
    /* phi = pi (1 - 2 u), theta = pi (1 - v): cos phi = -cos(2 pi u), sin phi = sin(2 pi u),
     * cos theta = -cos(2 pi v / 2), sin theta = sin(2 pi v / 2) (kernels/common.h) */
    float2 turn_u = cos_sin_turn(uv.x), turn_v = cos_sin_turn(0.5f * uv.y);
    float sin_theta = turn_v.y, cos_theta = -turn_v.x;
    if (!(sin_theta > 0.0f)) return false;
    ls->wi = envmap_from_map(scene, l, (float3)(-sin_theta * turn_u.x, sin_theta * turn_u.y, cos_theta));
    ls->dist = INF_F;
    ls->pdf = p / (2.0f * M_PI_F * M_PI_F * sin_theta);
    ls->li = envmap_lookup(scene, l, uv);
    ls->delta = 0;
    return isfinite(ls->pdf);
}

/* Prefetching for packets of paths (kernels/accumulate.cl): the map's reads miss the caches
 * (its records and tables are tens of MiB), and one path's misses wait on each other; touching
 * every lane's lines first lets the misses of the lanes overlap. Each reads what the real
 * lookup or draw will, changing no value. */

#ifdef PACKET_PATHS
/* The records that the lookups and pdfs of the escaping lanes (escaping[k]) will read, their
 * map positions computed together in vector code from the packet's directions (dx, dy, dz):
 * atan2 as atan2_poly, acos by Abramowitz and Stegun 4.4.45 (within 7e-5 radians; a prefetch
 * needs only the texel), where one lane at a time with the exact uv was a tenth of a render. */
inline void envmap_prefetch_escapes(const SceneData* scene, floatb dx, floatb dy, floatb dz,
                                    const bool* escaping) {
    __global const Light* l = &scene->lights[ENVMAP_LIGHT];
    __global const TextureImage* img = &scene->texture_images[l->material];
    __global const float4* rec = envmap_records(scene, l);
    __global const float* m = envmap_data(scene, l);
    int w = img->width, h = img->height;
    floatb x = m[0] * dx + m[1] * dy + m[2] * dz, y = m[3] * dx + m[4] * dy + m[5] * dz;
    floatb z = m[6] * dx + m[7] * dy + m[8] * dz;
    floatb ax = fabs(x), ay = fabs(y), az = fmin(fabs(z), 1.0f);
    floatb a = fmin(ax, ay) / fmax(fmax(ax, ay), 1e-37f), s = a * a;
    floatb phi = ATAN_UNIT_POLY(a, s);
    phi = select(phi, 0.5f * PI - phi, ay > ax);
    phi = select(phi, PI - phi, x < 0.0f);
    phi = select(phi, -phi, y < 0.0f);
    floatb theta = sqrt(1.0f - az) *
                   (1.5707288f + az * (-0.2121144f + az * (0.0742610f - 0.0187293f * az)));
    theta = select(theta, PI - theta, z < 0.0f);
    float shift = l->radius != 0.0f ? 0.5f : 0.0f; /* linear: texel centres */
    floatb fx = (0.5f - phi * INV_TWO_PI) * (float)w - shift;
    floatb fy = (1.0f - theta * INV_PI) * (float)h - shift;
    int column[PACKET_LANES], row[PACKET_LANES];
    vstore8(clamp(convert_int8(floor(fx)), -1, w - 1), 0, column); /* PACKET_LANES is 8 */
    vstore8(clamp(convert_int8(floor(fy)), 0, h - 1), 0, row);
    for (int k = 0; k < PACKET_LANES; ++k) {
        if (!escaping[k]) continue;
        int i = column[k] < 0 ? column[k] + w : column[k], j = row[k];
        int i1 = i + 1 == w ? 0 : i + 1, j1 = min(j + 1, h - 1);
        PREFETCH(&rec[j * w + i]);
        PREFETCH(&rec[j * w + i1]);
        PREFETCH(&rec[j1 * w + i]);
        PREFETCH(&rec[j1 * w + i1]);
    }
}
#endif

/* The first half of sample_light's envmap draw with the uniforms u: the row (its table is
 * small and cached), the prefetch of the row's alias entry that the column's draw reads;
 * returns the row, -1 where the light picked is not the map. */
inline int envmap_prefetch_draw(const SceneData* scene, float4 u) {
    if (pick_light(scene, u.xy) != ENVMAP_LIGHT) return -1;
    __global const Light* l = &scene->lights[ENVMAP_LIGHT];
    __global const TextureImage* img = &scene->texture_images[l->material];
    int w = img->width, h = img->height, rows = l->radius != 0.0f ? h + 1 : h;
    __global const float* table = envmap_rows(scene, l, w, h);
    float dv = u.z;
    int r = alias_draw(table, 2, rows, &dv);
    int k = min((int)(u.w * (float)w), w - 1);
    PREFETCH(table + 2 * rows + 2 * (w * r + k));
    return r;
}

/* The second half: the column from the entry prefetched, and the prefetch of the records
 * that the sample's density and radiance read. */
inline void envmap_prefetch_cell(const SceneData* scene, float4 u, int r) {
    __global const Light* l = &scene->lights[ENVMAP_LIGHT];
    __global const TextureImage* img = &scene->texture_images[l->material];
    __global const float4* rec = envmap_records(scene, l);
    int w = img->width, h = img->height;
    bool linear = l->radius != 0.0f;
    int rows = linear ? h + 1 : h;
    float du = u.w;
    int c = alias_draw(envmap_rows(scene, l, w, h) + 2 * rows + 2 * w * r, 2, w, &du);
    int rb = linear ? max(r - 1, 0) : r, rt = min(r, h - 1);
    int c1 = c + 1 == w ? 0 : c + 1;
    PREFETCH(&rec[rb * w + c]);
    PREFETCH(&rec[rb * w + c1]);
    PREFETCH(&rec[rt * w + c]);
    PREFETCH(&rec[rt * w + c1]);
}
#endif

/* Pick a light in proportion to power and sample it from the shading point ref (depth and
 * counts: the vertex's bounces and bounce counts, for the light path texture). */
inline bool sample_light(const SceneData* scene, float3 ref, float4 u, int depth, uint counts,
                         LightSample* ls) {
    if (scene->light_count == 0) return false;
    __global const Light* l = &scene->lights[pick_light(scene, u.xy)];
    bool ok = false;
#ifdef HAS_PRIMITIVE_LIGHTS
    if (l->primitive >= 0) ok = sample_primitive_light(scene, l, ref, u.zw, depth, counts, ls);
#endif
#ifdef HAS_LIGHT_DELTA_POINT
    if (l->primitive < 0 && (l->type == LIGHT_POINT || l->type == LIGHT_SPOT))
        ok = sample_point_light(l, ref, ls);
#endif
#ifdef HAS_LIGHT_SUN
    if (l->type == LIGHT_SUN) ok = sample_sun_light(l, u.zw, ls);
#endif
#ifdef HAS_ENVMAP
    if (l->type == LIGHT_ENVMAP) ok = sample_envmap(scene, l, u.zw, ls);
#endif
    ls->pdf *= l->pmf;
    return ok && ls->pdf > 0.0f;
}

#ifdef HAS_LIGHT_SUN
/* The solid-angle pdf, selection included, with which light sampling gives the direction dir
 * towards the sun l: 0 outside its disk, and for a delta sun (which no ray can hit). */
inline float sun_direction_pdf(__global const Light* l, float3 dir) {
    float omc = l->one_minus_cos_angle;
    if (omc <= 0.0f || one_minus_cos_between(dir, -V3(l->direction)) > omc) return 0.0f;
    return l->pmf * uniform_cone_pdf(omc);
}
#endif

/* Radiance of the extended suns seen along a ray that left the scene, each weighted against
 * light sampling as the integrator requires (per light, so overlapping suns stay unbiased). */
inline float3 sun_radiance(const SceneData* scene, float3 dir, bool specular_bounce, float bsdf_pdf) {
    float3 total = (float3)(0.0f);
#ifdef HAS_LIGHT_SUN
    for (int i = 0; i < scene->light_count; ++i) {
        __global const Light* l = &scene->lights[i];
        if (l->type != LIGHT_SUN) break; /* the suns come first */
        float pdf = sun_direction_pdf(l, dir);
        if (pdf > 0.0f) total += V3(l->radiance) * emission_weight(specular_bounce, bsdf_pdf, pdf);
    }
#endif
    return total;
}

/* Radiance of the environment map seen along a ray that left the scene, weighted against
 * light sampling as the integrator requires (0 without an envmap). */
inline float3 environment_radiance(const SceneData* scene, float3 dir, bool specular_bounce,
                                   float bsdf_pdf) {
#ifdef HAS_ENVMAP
    float pdf;
    float3 le = envmap_radiance_pdf(scene, dir, &pdf);
    return le * emission_weight(specular_bounce, bsdf_pdf, pdf);
#else
    return (float3)(0.0f);
#endif
}

#ifdef TEST_KERNELS /* tests/harness.py builds these; renders leave them out */
#ifdef HAS_ENVMAP
/* For tests: the envmap's radiance and pdf (selection included) along `count` directions. */
__kernel void envmap_eval_batch(SCENE_ARGS, int count, __global const float* dir_in,
                                __global float* radiance_out, __global float* pdf_out) {
    int i = get_global_id(0);
    if (i >= count) return;
    SCENE_INIT;
    float pdf;
    vstore3(envmap_radiance_pdf(&scene, normalize(vload3(i, dir_in)), &pdf), i, radiance_out);
    pdf_out[i] = pdf;
}
#endif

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
    bool ok = sample_light(&scene, ref, u_in[i], 0, 0u, &ls);
    vstore3(ok ? ls.wi : (float3)(0.0f), i, wi_out);
    dist_out[i] = ok ? ls.dist : 0.0f;
    vstore3(ok ? ls.li : (float3)(0.0f), i, li_out);
    pdf_out[i] = ok ? ls.pdf : 0.0f;
}

/* For tests: the pdf with which sample_light produces direction wi from ref when the ray along
 * wi hits the light's primitive at hit (normal hit_normal), selection included. */
__kernel void light_pdf_batch(SCENE_ARGS, int count, __global const int* light_in,
                              __global const float* ref_in, __global const float* hit_in,
                              __global const float* normal_in, __global float* pdf_out) {
    int i = get_global_id(0);
    if (i >= count) return;
    SCENE_INIT;
    __global const Light* l = &scene.lights[light_in[i]];
    pdf_out[i] = l->pmf * primitive_light_pdf(&scene, l, vload3(i, ref_in), vload3(i, hit_in),
                                              vload3(i, normal_in));
}
#endif
