/* darts' perspective camera with an optional thin lens. The camera looks along its local -z;
 * pixel (0, 0) is the top-left corner; the filter is a box over the pixel. */

/* Uniform point in a regular polygon inscribed in the unit circle (Blender's aperture blades):
 * pick one of its triangles (all of equal area), then a uniform point in it. */
inline float2 sample_regular_polygon(float2 u, int blades, float rotation) {
    float k = floor(u.x * (float)blades);
    float ux = u.x * (float)blades - k; /* reuse the remainder as a fresh uniform */
    float a0 = rotation + 2.0f * PI * k / (float)blades;
    float a1 = a0 + 2.0f * PI / (float)blades;
    float2 b = sample_uniform_triangle((float2)(ux, u.y));
    float2 p1 = (float2)(cos(a0), sin(a0)), p2 = (float2)(cos(a1), sin(a1));
    return b.x * p1 + b.y * p2; /* the third vertex is the centre */
}

inline Ray camera_ray(__global const Camera* cam, float px, float py, float2 lens_u) {
    float sx = (2.0f * px / (float)cam->width - 1.0f) * cam->tan_half_fov * cam->aspect;
    float sy = (1.0f - 2.0f * py / (float)cam->height) * cam->tan_half_fov;
    float3 d = (float3)(sx, sy, 1.0f); /* z along the viewing direction */
    float3 origin = (float3)(0.0f);
    if (cam->lens_radius > 0.0f) {
        float3 focus = d * cam->focus_distance;
        float2 lens = cam->aperture_blades >= 3
                          ? sample_regular_polygon(lens_u, cam->aperture_blades, cam->aperture_rotation)
                          : sample_concentric_disk(lens_u);
        lens *= cam->lens_radius;
        lens.x /= cam->aperture_ratio;
        origin = (float3)(lens.x, lens.y, 0.0f);
        d = focus - origin;
    }
    /* one normalization, after the linear map to world space: scaling d first would not
     * change the direction; written out so that camera_rays computes it bit for bit */
    Ray ray;
    ray.origin = V3(cam->origin) + origin.x * V3(cam->right) + origin.y * V3(cam->up);
    float3 dir = d.x * V3(cam->right) + d.y * V3(cam->up) + d.z * V3(cam->forward);
    ray.dir = dir * (1.0f / sqrt(dir.x * dir.x + dir.y * dir.y + dir.z * dir.z));
    return ray;
}

#ifdef RAY_BUNDLES
/* The camera rays of samples sample .. sample + count - 1 of pixel (x, y), and their random
 * number streams after the camera's draw: camera_ray's arithmetic lane by lane for a pinhole
 * camera, the loop of camera_ray calls for a lens. In vector code, against the loop: 1.04-1.05x
 * on the 1M-triangle render of benchmarks/bench_meshes.py (16 lanes, one process, same image). */
inline void camera_rays(__global const Camera* cam, uint pixel, uint x, uint y, uint sample,
                        int count, uint seed, Ray* rays, Rng* rngs) {
    floatb u[4];
    lane_uniforms(pixel, sample, 0u, seed, u);
    float lane_u[4][BUNDLE_RAYS];
    for (int i = 0; i < 4; ++i) vstoreb(u[i], 0, lane_u[i]);
    for (int k = 0; k < count; ++k) {
        rngs[k] = rng_make(pixel, sample + (uint)k, seed);
        rngs[k].dimension = 1u;
    }
    if (cam->lens_radius > 0.0f) {
        for (int k = 0; k < count; ++k) {
            float2 lens_u = (float2)(lane_u[2][k], lane_u[3][k]);
            rays[k] = camera_ray(cam, (float)x + lane_u[0][k], (float)y + lane_u[1][k], lens_u);
        }
        return;
    }
    floatb px = (float)x + u[0], py = (float)y + u[1];
    floatb sx = (2.0f * px / (float)cam->width - 1.0f) * cam->tan_half_fov * cam->aspect;
    floatb sy = (1.0f - 2.0f * py / (float)cam->height) * cam->tan_half_fov;
    floatb sz = (floatb)(1.0f);
    float3 right = V3(cam->right), up = V3(cam->up), forward = V3(cam->forward);
    floatb dx = sx * right.x + sy * up.x + sz * forward.x;
    floatb dy = sx * right.y + sy * up.y + sz * forward.y;
    floatb dz = sx * right.z + sy * up.z + sz * forward.z;
    floatb inv = 1.0f / sqrt_lanes(dx * dx + dy * dy + dz * dz);
    float lane_d[3][BUNDLE_RAYS];
    vstoreb(dx * inv, 0, lane_d[0]);
    vstoreb(dy * inv, 0, lane_d[1]);
    vstoreb(dz * inv, 0, lane_d[2]);
    float3 origin = V3(cam->origin) + 0.0f * right + 0.0f * up; /* camera_ray's, lens at 0 */
    for (int k = 0; k < count; ++k) {
        rays[k].origin = origin;
        rays[k].dir = (float3)(lane_d[0][k], lane_d[1][k], lane_d[2][k]);
    }
}
#endif
