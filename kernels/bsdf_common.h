/* The material a BSDF reads: the scene's record in global memory, or in scenes with textures a
 * private copy whose textured fields hold their values at the hit (kernels/textures.cl
 * textured_material), so that no BSDF needs to know about textures. */
#ifdef HAS_TEXTURES
typedef const Material* MaterialRef;
#else
typedef __global const Material* MaterialRef;
#endif

/* What every BSDF returns from sampling. Directions are in the local shading frame (z is the
 * shading normal); wo points towards the viewer, wi towards the light. */
typedef struct BsdfSample {
    float3 wi;
    float3 weight; /* f * |cos theta_i| / pdf */
    float pdf;     /* solid-angle pdf; meaningless for delta samples */
    int delta;     /* a specular (non-evaluable) lobe */
} BsdfSample;

/* Fresnel reflectance of a dielectric interface; eta = n_incident / n_transmitted. */
inline float fresnel_dielectric(float cos_i, float eta, float* cos_t) {
    float sin2_t = eta * eta * fmax(0.0f, 1.0f - cos_i * cos_i);
    if (sin2_t >= 1.0f) {
        *cos_t = 0.0f;
        return 1.0f;
    }
    float ct = safe_sqrt(1.0f - sin2_t);
    *cos_t = ct;
    float rs = (eta * cos_i - ct) / (eta * cos_i + ct);
    float rp = (cos_i - eta * ct) / (cos_i + eta * ct);
    return 0.5f * (rs * rs + rp * rp);
}
