/* Participating media (pyrt/media.py): homogeneous media with a Henyey-Greenstein phase
 * function, which medium a ray is in, free-flight sampling, and the transmittance of shadow
 * rays. Written once for every scene with media: such scenes use the one-ray traversal
 * (pyrt/flatten.py), and kernels/volpath.cl is the integrator that calls this.
 *
 * Spectral MIS (Miller, Georgiev and Jarosz 2019; pbrt-v4's rescaled path probabilities): a
 * path samples distances in one "hero" RGB channel h, chosen uniformly per path, and carries
 * beta = f / p_h together with r_u = p_c / p_h (the path's pdf had channel c been the hero)
 * and r_l (the same for the light-sampling strategy at the next vertex); its estimate is
 * beta L / mean(r_u + r_l): the balance heuristic over channels and strategies, so a medium
 * whose channels differ by 1e3 converges without coloured noise.
 *
 * Per segment of length d in a medium (T = exp(-sigma_t d) per channel):
 *   absorbing only (no scattering, no null part): T analytically, in paths and shadow rays;
 *   scattering, no null part: paths sample a free flight with sigma_t of the hero (passing
 *     with probability T_h), shadow rays take T analytically (their pdf does not depend on T);
 *   with a null part (real fraction < 1): delta tracking against the majorant in paths,
 *     ratio tracking in shadow rays, each collision weighted as in pbrt-v4. */

#if defined(INTEGRATOR_VOLPATH) || defined(TEST_KERNELS)

#define INV_FOUR_PI 0.07957747154594766788f

/* exp(-sigma d) per channel; 1 where sigma is 0, also for d = inf. */
inline float3 exp_neg(float3 sigma, float d) {
    float3 x = (float3)(sigma.x > 0.0f ? sigma.x * d : 0.0f, sigma.y > 0.0f ? sigma.y * d : 0.0f,
                        sigma.z > 0.0f ? sigma.z * d : 0.0f);
    return exp(-x);
}

/* T_c / T_h = exp(-(sigma_c - sigma_h) d) per channel without dividing two underflowed
 * numbers; the exponent is capped so that a rare long pass cannot overflow. */
inline float3 exp_ratio(float3 sigma, float sigma_h, float d) {
    float3 x = (sigma - sigma_h) * d;
    x = (float3)(sigma.x == sigma_h ? 0.0f : x.x, sigma.y == sigma_h ? 0.0f : x.y,
                 sigma.z == sigma_h ? 0.0f : x.z);
    return exp(-fmax(x, (float3)(-80.0f)));
}

inline float channel(float3 v, int c) { return c == 0 ? v.x : (c == 1 ? v.y : v.z); }
inline float mean3(float3 v) { return (v.x + v.y + v.z) * (1.0f / 3.0f); }

/* ---- Henyey-Greenstein phase function ----
 * p(theta) = (1 - g^2) / (4 pi (1 + g^2 - 2 g cos theta)^(3/2)), theta between the directions
 * of travel before (dir) and after (wi); g > 0 scatters forwards. A lobe of g < 0 is the lobe
 * of |g| around -dir. The denominator is (1 - g)^2 + 2 g (1 - cos theta), with 1 - cos theta
 * from |a - b|^2 / 2: at g = 0.999 the textbook 1 + g^2 - 2 g cos theta loses 10% to
 * cancellation near theta = 0. */
inline float hg_pdf_omc(float a, float one_minus_cos) {
    float d = sqr(1.0f - a) + 2.0f * a * one_minus_cos;
    return INV_FOUR_PI * (1.0f - a) * (1.0f + a) / (d * sqrt(d));
}

inline float hg_pdf(float g, float3 dir, float3 wi) {
    float3 axis = g < 0.0f ? -dir : dir;
    return hg_pdf_omc(fabs(g), one_minus_cos_between(axis, wi));
}

/* Sample the phase function exactly (its weight is 1). Inverting the CDF,
 * s = (1 - g^2) / (1 + g - 2 g u) and cos theta = (1 + g^2 - s^2) / (2 g), which is
 * 1 - cos theta = (1 - g) u (s + 1 - g) / (1 + g - 2 g u): no division by g, no cancellation
 * (and 2 u, the uniform sphere, at g = 0). */
inline float3 hg_sample(float g, float3 dir, float2 u, float* pdf) {
    float a = fabs(g);
    float3 axis = g < 0.0f ? -dir : dir;
    float denom = 1.0f + a - 2.0f * a * u.x;
    float s = (1.0f - a) * (1.0f + a) / denom;
    float omc = clamp((1.0f - a) * u.x * (s + 1.0f - a) / denom, 0.0f, 2.0f);
    float sin_theta = safe_sqrt(omc * (2.0f - omc));
    float2 cs = cos_sin_turn(u.y);
    *pdf = hg_pdf_omc(a, omc);
    float3 w = (float3)(sin_theta * cs.x, sin_theta * cs.y, 1.0f - omc);
    return to_world(frame_from_normal(axis), w);
}

/* ---- Which medium a ray is in ----
 * The closed surfaces whose interior media a ray is inside, innermost last. A ray enters a
 * material's interior medium where it crosses one of its surfaces against the geometric normal
 * (outward: pyrt/scene.py turns inward-wound meshes), and leaves it crossing along the normal:
 * the innermost entry of that material is removed, so the medium outside a closed surface is
 * the one the ray was in before, and where closed surfaces overlap the one entered last wins.
 * With none, the ray is in the world medium (the camera's, -1: vacuum). */
#ifndef MEDIUM_STACK_SIZE
#define MEDIUM_STACK_SIZE 8
#endif

typedef struct MediumStack {
    int world;
    int depth;
#ifdef HAS_MEDIA
    int material[MEDIUM_STACK_SIZE];
    int medium[MEDIUM_STACK_SIZE];
#endif
} MediumStack;

inline MediumStack medium_stack(int world_medium) {
    MediumStack s;
    s.world = world_medium;
    s.depth = 0;
    return s;
}

#ifdef HAS_MEDIA
inline int medium_now(const MediumStack* s) {
    return s->depth > 0 ? s->medium[s->depth - 1] : s->world;
}
#else
inline int medium_now(const MediumStack* s) { return -1; }
#endif

/* A ray going along dir through a surface of material `material` whose geometric normal is ng. */
inline void cross_boundary(const SceneData* scene, MediumStack* s, int material, float3 ng,
                           float3 dir) {
#ifdef HAS_MEDIA
    int inside = scene->materials[material].medium_inside;
    if (inside < 0) return; /* not a medium boundary: the medium goes on through it */
    if (dot(dir, ng) < 0.0f) {
        if (s->depth == MEDIUM_STACK_SIZE) { /* deeper than the stack: forget the outermost */
            for (int i = 1; i < MEDIUM_STACK_SIZE; ++i) {
                s->material[i - 1] = s->material[i];
                s->medium[i - 1] = s->medium[i];
            }
            s->depth -= 1;
        }
        s->material[s->depth] = material;
        s->medium[s->depth] = inside;
        s->depth += 1;
        return;
    }
    for (int i = s->depth - 1; i >= 0; --i) {
        if (s->material[i] != material) continue;
        for (int j = i + 1; j < s->depth; ++j) {
            s->material[j - 1] = s->material[j];
            s->medium[j - 1] = s->medium[j];
        }
        s->depth -= 1;
        return;
    }
#endif
}

#ifdef HAS_MEDIA
/* ---- Free flights ---- */
#define MEDIUM_PASS 0    /* the flight reached t_max (a surface, or infinity) */
#define MEDIUM_SCATTER 1 /* a real scattering event at *t */
#define MEDIUM_ABSORB 2  /* absorbed: the path ends */

/* Collisions a free flight or a shadow ray's ratio tracking takes at most in one segment: far
 * more than any real fraction above 1e-3 needs at optical depth 100 (Russian roulette ends
 * ratio tracking once the estimate is small). Past it the path ends, and the shadow ray's
 * rest is attenuated analytically. */
#define MAX_NULL_COLLISIONS 4096

inline float free_flight(float sigma_h, float u) {
    return sigma_h > 0.0f ? -log1p(-u) / sigma_h : INF_F;
}

/* Sample where the ray, in medium m up to t_max, next scatters (or is absorbed), updating the
 * path's beta, r_u and r_l (see the top of this file). */
inline int sample_medium(__global const Medium* m, float t_max, int hero, Rng* rng, float3* beta,
                         float3* r_u, float3* r_l, float* t_out) {
    float3 sigma_a = V3(m->sigma_a), sigma_s = V3(m->sigma_s), maj = V3(m->sigma_maj);
    if (!m->scatters && !m->has_null) {
        *beta *= exp_neg(maj, t_max); /* pdf 1 for every channel: r_u, r_l unchanged */
        return MEDIUM_PASS;
    }
    float maj_h = channel(maj, hero);
    float t = 0.0f;
    for (int collision = 0; collision < MAX_NULL_COLLISIONS; ++collision) {
        float4 u = rng_next4(rng);
        float dt = free_flight(maj_h, u.x);
        if (dt >= t_max - t) {
            float seg = t_max - t;
            float3 ratio = exp_ratio(maj, maj_h, seg); /* T_c / T_h */
            *beta *= ratio;
            *r_u *= ratio;
            /* the light strategy passes with probability T_c under ratio tracking, with 1
             * (analytic transmittance) without a null part */
            *r_l *= m->has_null ? ratio : exp_ratio((float3)(0.0f), maj_h, seg);
            return MEDIUM_PASS;
        }
        t += dt;
        float3 ratio = exp_ratio(maj, maj_h, dt);
        float pa = channel(sigma_a, hero) / maj_h, ps = channel(sigma_s, hero) / maj_h;
        float3 sigma_n = fmax(maj - sigma_a - sigma_s, (float3)(0.0f));
        float sn_h = channel(sigma_n, hero);
        if (u.y < pa || (sn_h <= 0.0f && !(ps > 0.0f))) return MEDIUM_ABSORB;
        if (u.y < pa + ps || sn_h <= 0.0f) {
            float3 f = ratio * (sigma_s / channel(sigma_s, hero));
            *beta *= f;
            *r_u *= f;
            *t_out = t;
            return MEDIUM_SCATTER;
        }
        /* a null collision: the flight goes on */
        *beta *= ratio * (sigma_n / sn_h);
        *r_u *= ratio * (sigma_n / sn_h);
        *r_l *= ratio * (maj / sn_h);
        if (is_black(*beta)) return MEDIUM_ABSORB;
    }
    return MEDIUM_ABSORB;
}

/* The transmittance of a shadow-ray segment of length d in medium m, into *tr, with the
 * factors that the path strategy's (*r_u) and the light strategy's (*r_l) pdfs of the segment
 * take, for spectral MIS. */
inline void segment_transmittance(__global const Medium* m, float d, int hero, Rng* rng,
                                  float3* tr, float3* r_u, float3* r_l) {
    float3 sigma_a = V3(m->sigma_a), sigma_s = V3(m->sigma_s), maj = V3(m->sigma_maj);
    if (!m->has_null) {
        float3 t = exp_neg(sigma_a + sigma_s, d);
        *tr *= t;
        if (m->scatters) *r_u *= t; /* a path passes with probability T, a shadow ray with 1 */
        return;
    }
    /* ratio tracking: tentative collisions at the hero's majorant rate, each weighting the
     * estimate by sigma_n / sigma_maj */
    float maj_h = channel(maj, hero);
    float3 sigma_n = fmax(maj - sigma_a - sigma_s, (float3)(0.0f));
    float t = 0.0f;
    for (int collision = 0; collision < MAX_NULL_COLLISIONS; ++collision) {
        float4 u = rng_next4(rng);
        float dt = free_flight(maj_h, u.x);
        if (dt >= d - t) {
            float3 ratio = exp_ratio(maj, maj_h, d - t);
            *tr *= ratio;
            *r_u *= ratio;
            *r_l *= ratio;
            return;
        }
        t += dt;
        float3 ratio = exp_ratio(maj, maj_h, dt) * (1.0f / maj_h);
        *tr *= ratio * sigma_n;
        *r_l *= ratio * maj;
        *r_u *= ratio * sigma_n;
        if (is_black(*tr)) return;
        /* Russian roulette once the estimate is small (pbrt-v4's rule) */
        float q = max_component(*tr / mean3(*r_l + *r_u));
        if (q < 0.05f) {
            if (u.y < 0.75f) {
                *tr = (float3)(0.0f);
                return;
            }
            *tr *= 4.0f;
        }
    }
    *tr *= exp_neg(sigma_a + sigma_s, d - t);
}


#if defined(HAS_LIGHT_DELTA_POINT) && !defined(NO_EQUIANGULAR) /* NO_EQUIANGULAR: for A/B */
/* ---- Equiangular sampling (Kulla and Fajardo 2012) ----
 * Single scattering from a delta point or spot light in thin fog: a free flight stops where
 * the medium is dense, not where the light is bright, so a second distance strategy samples
 * the segment start + s dir, s in [0, length], toward the light at c. With t_c = dot(c -
 * start, dir) (the foot of the perpendicular) and h the light's distance from the line, s =
 * t_c + h tan(theta) for theta uniform between the angles of the segment's ends:
 * pdf(s) = h / ((theta_b - theta_a) (h^2 + (s - t_c)^2)), the inverse square law along the
 * line. kernels/volpath.cl combines it with the free flight by the balance heuristic, over the
 * RGB channels as everywhere (the free flight's density of scattering at s is sigma_s T(s) per
 * channel), in media without a null part. */
#define EQUIANGULAR

typedef struct MediumSegment {
    float3 start, dir;
    float length; /* INF_F for a ray that leaves the scene */
} MediumSegment;

inline bool equiangular_angles(const MediumSegment* seg, float3 c, float* t_c, float* h,
                               float* theta_a, float* theta_b) {
    float3 to = c - seg->start;
    *t_c = dot(to, seg->dir);
    *h = length(to - *t_c * seg->dir);
    if (!(*h > 0.0f)) return false; /* the light on the line: no angle to sample */
    *theta_a = atan2(-*t_c, *h);
    *theta_b = isinf(seg->length) ? 0.5f * PI : atan2(seg->length - *t_c, *h);
    return *theta_b > *theta_a;
}

inline float equiangular_pdf(const MediumSegment* seg, float3 c, float s) {
    float t_c, h, theta_a, theta_b;
    if (!(s >= 0.0f && s <= seg->length)) return 0.0f;
    if (!equiangular_angles(seg, c, &t_c, &h, &theta_a, &theta_b)) return 0.0f;
    float x = s - t_c;
    return h / ((theta_b - theta_a) * fma(h, h, x * x));
}

inline bool equiangular_sample(const MediumSegment* seg, float3 c, float u, float* s,
                               float* pdf) {
    float t_c, h, theta_a, theta_b;
    if (!equiangular_angles(seg, c, &t_c, &h, &theta_a, &theta_b)) return false;
    float x = h * tan(mix(theta_a, theta_b, u));
    *s = clamp(t_c + x, 0.0f, seg->length);
    *pdf = h / ((theta_b - theta_a) * fma(h, h, x * x));
    return *pdf > 0.0f && isfinite(*pdf) && isfinite(*s);
}

/* The free flight's density of scattering at s, per channel (no null part): sigma_s T(s). */
inline float3 scatter_density(__global const Medium* m, float s) {
    return V3(m->sigma_s) * exp_neg(V3(m->sigma_s) + V3(m->sigma_a), s);
}
#endif /* HAS_LIGHT_DELTA_POINT */
#endif /* HAS_MEDIA */

/* The stretch of a medium that a ray spawned at o, offset from the surface point p (normal
 * ng) to keep it off the surface, skips between the surface and o: |o - p| / |cos|, the
 * length of a slab's chord of that thickness (capped for grazing directions). Free flights
 * and shadow segments add it to their first segment, so that a medium 1e-4 thick at |p| ~ 1
 * keeps all of its optical depth (it lost 1% to the offset). */
inline float spawn_gap(float3 p, float3 o, float3 ng, float3 dir) {
    return length(o - p) / fmax(fabs(dot(dir, ng)), 1e-3f);
}

/* ---- Coincident boundaries ----
 * Closed surfaces may share a face: two boxes of media touching, a smoke box standing on the
 * floor. A ray spawned past a boundary by offset_origin would skip the other surface there. So
 * a ray that goes through a surface restarts a little before the point, on its new line, at
 * t = -delta from the point (delta: offset_origin's distance over |cos|), and passes the
 * primitives it crossed there while t <= 2 delta (RayTri's skip list): the other surfaces at
 * that point are found and crossed too, in whichever order the float tests give them, and a
 * segment's medium is sampled from the point on (gap -delta). The crossings are kept with
 * their normals, so that a direction that turns back at that point (a reflection off the
 * floor under the box, a light sampled from there) undoes the ones it turns back across. */
typedef struct Crossings {
    int count;    /* surfaces crossed at the point the ray restarted before; 0: none */
    float skip_t; /* the ray's t up to which they lie at that point */
    int entered;  /* bit i: crossing i went against the normal (into the interior) */
    int primitive[SKIP_MAX];
    int material[SKIP_MAX];
    float3 ng[SKIP_MAX]; /* geometric normals */
} Crossings;

inline Crossings no_crossings(void) {
    Crossings c;
    c.count = 0;
    c.skip_t = 0.0f;
    c.entered = 0;
    return c;
}

/* Does a hit at t lie at the point of the crossings? */
inline bool at_crossings(const Crossings* c, float t) { return c->count > 0 && t <= c->skip_t; }

/* The closest hit of a ray that passes the surfaces it crossed at its restart point. */
inline bool intersect_passing(const SceneData* scene, Ray ray, float tmax, const Crossings* c,
                              Hit* hit) {
#ifdef RAY_SKIPS
    if (c->count == 0) return intersect_scene(scene, ray, tmax, false, hit);
    return intersect_scene_skipping(scene, ray, tmax, c->primitive, c->count, c->skip_t, hit);
#else
    return intersect_scene(scene, ray, tmax, false, hit);
#endif
}

/* Undo, in s, the crossings at this point that direction dir turns back across. */
inline void turn_back(const SceneData* scene, const Crossings* c, MediumStack* s, float3 dir) {
    for (int i = c->count - 1; i >= 0; --i) {
        bool went_in = (c->entered >> i) & 1;
        float side = dot(dir, c->ng[i]);
        if (went_in ? side > 0.0f : side < 0.0f) {
            cross_boundary(scene, s, c->material[i], c->ng[i], dir);
        }
    }
}

/* The ray, which found surface sf at t (primitive prim), goes through it along new_dir (its
 * own direction through a transparent boundary, or a refraction): the medium changes as
 * cross_boundary says, and the ray restarts before the point with the crossing recorded (or,
 * grazing or past SKIP_MAX crossings at one point, past the point with offset_origin). *gap
 * is what the next segment's medium adds to the hit distance (kernels/volpath.cl). */
inline void pass_through(const SceneData* scene, MediumStack* s, Crossings* c, Ray* ray,
                         float* gap, float t, int prim, const Surface* sf, float3 new_dir) {
    bool here = at_crossings(c, t);
    if (!here) c->count = 0;
    float cos_n = dot(new_dir, sf->ng);
    /* the same material crossed the same way at the same point is the same closed surface
     * met again (the triangle beside the one crossed, where the ray meets their edge) */
    bool again = false;
    for (int i = 0; i < c->count; ++i) {
        again |= c->material[i] == sf->material && ((c->entered >> i) & 1) == (cos_n < 0.0f);
    }
    if (!again) cross_boundary(scene, s, sf->material, sf->ng, new_dir);
#ifdef RAY_SKIPS
    bool past = c->count == SKIP_MAX || fabs(cos_n) < 1e-3f;
#else
    bool past = true;
#endif
    if (past) {
        ray->origin = offset_origin(sf->p, sf->ng, new_dir);
        ray->dir = new_dir;
        *gap = spawn_gap(sf->p, ray->origin, sf->ng, new_dir);
        c->count = 0;
        return;
    }
    int i = c->count++;
    c->primitive[i] = prim;
    c->material[i] = sf->material;
    c->ng[i] = sf->ng;
    c->entered = (c->entered & ((1 << i) - 1)) | (cos_n < 0.0f ? 1 << i : 0);
    bool same_line = new_dir.x == ray->dir.x && new_dir.y == ray->dir.y && new_dir.z == ray->dir.z;
    if (here && same_line) return; /* the ray already restarts before this point */
    /* from the point, not from the old origin: t's rounding (relative to t) may exceed delta */
    float delta = offset_distance(sf->p) / fabs(cos_n);
    ray->origin = sf->p - delta * new_dir;
    ray->dir = new_dir;
    *gap = -delta;
    c->skip_t = 2.0f * delta;
}

/* ---- Shadow rays ----
 * The transmittance from ray.origin along ray.dir over dist (plus `gap`, spawn_gap of the
 * origin, in the first medium), starting in the media of
 * `stack`: through any number of transparent boundaries (each tinting it by its colour and
 * changing the medium as a path would; its tint evaluated as the light path texture sees a
 * shadow ray from a vertex of `depth` bounces and bounce counts `counts`), 0 at any other
 * surface. *r_u and *r_l take
 * the segments' pdf factors (segment_transmittance). */
#ifndef MAX_NULL_CROSSINGS
#define MAX_NULL_CROSSINGS 64
#endif
inline float3 shadow_transmittance(const SceneData* scene, Ray ray, float dist, float gap,
                                   MediumStack stack, int hero, int depth, uint counts, Rng* rng,
                                   float3* r_u, float3* r_l) {
    float3 tr = (float3)(1.0f);
    Crossings crossed = no_crossings();
    for (int crossing = 0; crossing <= MAX_NULL_CROSSINGS; ++crossing) {
#ifdef HAS_MAT_TRANSPARENT
        Hit hit;
        bool found = intersect_passing(scene, ray, dist, &crossed, &hit);
        float seg = found ? hit.t : dist;
#else
        if (!visible(scene, ray, dist)) return (float3)(0.0f);
        float seg = dist;
#endif
#ifdef HAS_MEDIA
#ifdef HAS_MAT_TRANSPARENT
        if (!found && isinf(dist)) stack.depth = 0; /* leaving the scene: as in volpath.cl */
#endif
        int medium = medium_now(&stack);
        if (medium >= 0) {
            segment_transmittance(&scene->media[medium], fmax(seg + gap, 0.0f), hero, rng, &tr,
                                  r_u, r_l);
            if (is_black(tr)) return tr;
        }
#endif
#ifdef HAS_MAT_TRANSPARENT
        if (!found) return tr;
        Surface sf = surface_at(scene, ray, hit);
#ifdef HAS_TEX_LIGHT_PATH
        sf.path_depth = depth; /* the shading vertex's */
        sf.evaluation = LP_EVAL_SHADOW;
        sf.path_counts = counts; /* the vertex's, and the transparent surfaces passed before */
        counts = count_add(counts, COUNT_TRANSPARENT);
#endif
        float3 passed =
            material_transparency(scene, &sf, dot(sf.ns, -ray.dir), dot(sf.ng, ray.dir) < 0.0f);
        if (is_black(passed)) return passed;
        tr *= passed;
        float3 before = ray.origin;
        pass_through(scene, &stack, &crossed, &ray, &gap, hit.t, hit.primitive, &sf, ray.dir);
        dist -= dot(ray.origin - before, ray.dir);
        if (!(dist > 0.0f)) return tr;
#else
        return tr;
#endif
    }
    return (float3)(0.0f);
}
#endif /* INTEGRATOR_VOLPATH || TEST_KERNELS */
