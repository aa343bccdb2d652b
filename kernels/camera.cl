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
     * change the direction */
    Ray ray;
    ray.origin = V3(cam->origin) + origin.x * V3(cam->right) + origin.y * V3(cam->up);
    ray.dir = normalize(d.x * V3(cam->right) + d.y * V3(cam->up) + d.z * V3(cam->forward));
    return ray;
}
