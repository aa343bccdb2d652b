/* Composite materials (pyrt/materials.py): mix (f = (1 - t) f_a + t f_b) and add (f = f_a +
 * f_b), nested up to MAX_MATERIAL_NESTING levels. A path vertex resolves a composite to one
 * leaf material, picked with the probability of its weight (one-sample estimation of the sum:
 * E[w_leaf f_leaf / p_leaf] = sum of w f over the leaves), so every integrator and every BSDF
 * works on leaves only, and light sampling, BSDF sampling and MIS at the vertex all use the
 * leaf picked. A shadow ray needs no pick: it passes a composite by the expected transparency
 * of its leaves. */

#ifdef HAS_MAT_COMPOSITE
inline bool material_is_composite(__global const Material* m) {
    return m->type == MAT_MIX || m->type == MAT_ADD;
}

/* The weight of child b of a mix, seen along wo: its factor, or the Fresnel reflectance of a
 * dielectric of index factor_ior (Blender's Fresnel node: from the back side the ratio of the
 * indices inverts), or its factor texture's value at the surface point sf, clamped to [0, 1]
 * (path vertices and shadow rays through transparent leaves alike). cos_o = dot(shading
 * normal, wo), front: wo is on the geometric normal's side. */
inline float mix_weight_b(__global const Material* m, float cos_o, bool front,
                          const SceneData* scene, const Surface* sf) {
#ifdef HAS_TEXTURES
    if (m->texture[TEXTURED_FACTOR] >= 0) {
        return clamp(texture_gray(texture_eval(scene, m->texture[TEXTURED_FACTOR], sf)), 0.0f,
                     1.0f);
    }
#endif
    if (!(m->factor_ior > 0.0f)) return m->factor;
    float cos_t;
    return fresnel_dielectric(fabs(cos_o), front ? 1.0f / m->factor_ior : m->factor_ior, &cos_t);
}

/* The probability of child b of composite m, and the factor by which the child's BSDF is
 * weighted over its probability (1 for a mix, 2 for each half of an add). */
inline float composite_pick_b(__global const Material* m, float cos_o, bool front,
                              const SceneData* scene, const Surface* sf, float* weight) {
    if (m->type == MAT_ADD) {
        *weight = 2.0f;
        return 0.5f;
    }
    *weight = 1.0f;
    return mix_weight_b(m, cos_o, front, scene, sf);
}

/* The leaf material of the composite at surface point sf for this vertex, picked with the
 * uniform *u, which is rescaled to a fresh uniform (so the draw that picked can still drive
 * what follows, e.g. Russian roulette); *weight is multiplied by the leaf's weight over its
 * probability. */
inline int resolve_material(const SceneData* scene, const Surface* sf, float cos_o, bool front,
                            float* u, float* weight) {
    int index = sf->material;
    for (int level = 0; level <= MAX_MATERIAL_NESTING; ++level) {
        __global const Material* m = &scene->materials[index];
        if (!material_is_composite(m)) return index;
        float w;
        float p_b = composite_pick_b(m, cos_o, front, scene, sf, &w);
        *weight *= w;
        if (*u < p_b) {
            index = m->child[1];
            *u = *u / p_b;
        } else {
            index = m->child[0];
            *u = (*u - p_b) / (1.0f - p_b);
        }
        *u = fmin(*u, 0x1.fffffep-1f);
    }
    return index;
}
#endif

#ifdef HAS_MAT_TRANSPARENT
/* The tint of transparent leaf m at sf: its color, textured or not, through the function the
 * path's null boundary gets it from (kernels/textures.cl material_color_at via
 * textured_material), so a shadow ray and a path passing the same point see one value. */
inline float3 transparent_tint(const SceneData* scene, __global const Material* m,
                               const Surface* sf) {
#ifdef HAS_TEXTURES
    return material_color_at(scene, m, sf);
#else
    return V3(m->color);
#endif
}

/* The fraction of light that passes straight through the material at surface point sf (a
 * transparent leaf passes its tint, every other leaf nothing; a composite the weighted sum
 * over its leaves, textured factors evaluated at sf), walked depth first with an explicit
 * stack. cos_o and front as for mix_weight_b. */
inline float3 material_transparency(const SceneData* scene, const Surface* sf, float cos_o,
                                    bool front) {
#ifdef HAS_MAT_COMPOSITE
    int stack[MAX_MATERIAL_NESTING + 2];
    float stack_weight[MAX_MATERIAL_NESTING + 2];
    int top = 0;
    stack[0] = sf->material;
    stack_weight[0] = 1.0f;
    float3 passed = (float3)(0.0f);
    while (top >= 0) {
        __global const Material* m = &scene->materials[stack[top]];
        float weight = stack_weight[top--];
        if (material_is_composite(m)) {
            float w;
            float p_b = composite_pick_b(m, cos_o, front, scene, sf, &w);
            stack[++top] = m->child[0];
            stack_weight[top] = weight * w * (1.0f - p_b);
            stack[++top] = m->child[1];
            stack_weight[top] = weight * w * p_b;
        } else if (m->type == MAT_TRANSPARENT) {
            passed += weight * transparent_tint(scene, m, sf);
        }
    }
    return passed;
#else
    __global const Material* m = &scene->materials[sf->material];
    return m->type == MAT_TRANSPARENT ? transparent_tint(scene, m, sf) : (float3)(0.0f);
#endif
}
#endif
