/* darts' metal: the mirror direction plus a random point in a ball of radius `roughness`;
 * directions that end up below the surface are absorbed. It has no closed-form pdf, so it is
 * treated as a specular lobe (sampled, never evaluated). */

#ifdef HAS_MAT_METAL
inline bool metal_sample(MaterialRef m, float3 wo, float4 u, BsdfSample* s) {
    if (wo.z <= 0.0f) return false;
    float3 mirror = (float3)(-wo.x, -wo.y, wo.z);
    float3 ball = sample_uniform_sphere(u.xy) * cbrt(u.z);
    float3 d = mirror + m->roughness * ball;
    float len = length(d);
    if (len <= 0.0f) return false;
    s->wi = d / len;
    if (s->wi.z <= 0.0f) return false;
    s->weight = V3(m->color);
    s->pdf = 0.0f;
    s->delta = 1;
    return true;
}
#endif
