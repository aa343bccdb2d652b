/* darts' perspective camera with an optional thin lens. The camera looks along its local -z;
 * pixel (0, 0) is the top-left corner; the filter is a box over the pixel. PINHOLE_CAMERA
 * (pyrt.render.kernel_flags, for a camera of lens radius 0) leaves the lens out. */

#ifndef PINHOLE_CAMERA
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
#endif

/* camera_ray's arithmetic for T float (one ray) or floatb (kernels/common.h's lanes), written
 * once so that the lanes' rays are camera_ray's bit for bit. CAMERA_SCREEN: the camera-space
 * direction (sx, sy, 1) through pixel position (px, py), z along the viewing direction. */
#define CAMERA_SCREEN(T, cam, px, py, sx, sy)                                                  \
    T sx = (2.0f * (px) / (float)(cam)->width - 1.0f) * (cam)->tan_half_fov * (cam)->aspect; \
    T sy = (1.0f - 2.0f * (py) / (float)(cam)->height) * (cam)->tan_half_fov

/* The camera-space direction (dx, dy, dz) in world space, normalized, as (wx, wy, wz); SQRT is
 * sqrt or sqrt_lanes. One normalization after the linear map: scaling first would not change
 * the direction. */
#define CAMERA_WORLD_DIR(T, SQRT, cam, dx, dy, dz, wx, wy, wz)                                 \
    T wx, wy, wz;                                                                          \
    {                                                                                      \
        float3 right_ = V3((cam)->right), up_ = V3((cam)->up), forward_ = V3((cam)->forward); \
        T x_ = (dx) * right_.x + (dy) * up_.x + (dz) * forward_.x;                          \
        T y_ = (dx) * right_.y + (dy) * up_.y + (dz) * forward_.y;                          \
        T z_ = (dx) * right_.z + (dy) * up_.z + (dz) * forward_.z;                          \
        T inv_ = 1.0f / SQRT(x_ * x_ + y_ * y_ + z_ * z_);                                  \
        wx = x_ * inv_;                                                                    \
        wy = y_ * inv_;                                                                    \
        wz = z_ * inv_;                                                                    \
    }

inline Ray camera_ray(__global const Camera* cam, float px, float py, float2 lens_u) {
    CAMERA_SCREEN(float, cam, px, py, sx, sy);
    float3 d = (float3)(sx, sy, 1.0f);
    float3 origin = (float3)(0.0f);
#ifndef PINHOLE_CAMERA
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
#endif
    Ray ray;
    ray.origin = V3(cam->origin) + origin.x * V3(cam->right) + origin.y * V3(cam->up);
    CAMERA_WORLD_DIR(float, sqrt, cam, d.x, d.y, d.z, wx, wy, wz);
    ray.dir = (float3)(wx, wy, wz);
    return ray;
}

#if defined(RAY_BUNDLES) || defined(PACKET_PATHS)
/* The camera rays of lane k: pixel position (px[k], py[k]) and lens draw (lens_x[k],
 * lens_y[k]), into rays[0 .. count - 1]: camera_ray's arithmetic lane by lane for a pinhole
 * camera, the loop of camera_ray calls for a lens. In vector code, against the loop: 1.04-1.05x
 * on the 1M-triangle render of benchmarks/bench_meshes.py (16 lanes, one process, same image). */
inline void lane_camera_rays(__global const Camera* cam, floatb px, floatb py, floatb lens_x,
                             floatb lens_y, int count, Ray* rays) {
#ifndef PINHOLE_CAMERA
    if (cam->lens_radius > 0.0f) {
        float lane_px[LANES], lane_py[LANES], lane_lx[LANES], lane_ly[LANES];
        vstoreb(px, 0, lane_px);
        vstoreb(py, 0, lane_py);
        vstoreb(lens_x, 0, lane_lx);
        vstoreb(lens_y, 0, lane_ly);
        for (int k = 0; k < count; ++k) {
            float2 lens_u = (float2)(lane_lx[k], lane_ly[k]);
            rays[k] = camera_ray(cam, lane_px[k], lane_py[k], lens_u);
        }
        return;
    }
#endif
    CAMERA_SCREEN(floatb, cam, px, py, sx, sy);
    CAMERA_WORLD_DIR(floatb, sqrt_lanes, cam, sx, sy, (floatb)(1.0f), dx, dy, dz);
    float lane_d[3][LANES];
    vstoreb(dx, 0, lane_d[0]);
    vstoreb(dy, 0, lane_d[1]);
    vstoreb(dz, 0, lane_d[2]);
    /* camera_ray's origin with the lens at 0 */
    float3 origin = V3(cam->origin) + 0.0f * V3(cam->right) + 0.0f * V3(cam->up);
    for (int k = 0; k < count; ++k) {
        rays[k].origin = origin;
        rays[k].dir = (float3)(lane_d[0][k], lane_d[1][k], lane_d[2][k]);
    }
}
#endif

#ifdef RAY_BUNDLES
/* The camera rays of samples sample .. sample + count - 1 of pixel (x, y), and their random
 * number streams after the camera's draw. */
inline void camera_rays(__global const Camera* cam, uint pixel, uint x, uint y, uint sample,
                        int count, uint seed, Ray* rays, Rng* rngs) {
    floatb u[4];
    lane_uniforms((uintb)(pixel), (uintb)(sample) + LANE_INDEX, 0u, seed, u);
    for (int k = 0; k < count; ++k) {
        rngs[k] = rng_make(pixel, sample + (uint)k, seed);
        rngs[k].dimension = 1u;
    }
    lane_camera_rays(cam, (float)x + u[0], (float)y + u[1], u[2], u[3], count, rays);
}
#endif

#if defined(TEST_KERNELS) && (defined(RAY_BUNDLES) || defined(PACKET_PATHS))
/* For tests (tests/test_packet.py): lane k of work item i is pixel i LANES + k at sample
 * sample + k. Per lane, 14 floats: the camera ray's origin and direction and the two draws of
 * the vertex at `dimension`, from the vector code (lane_uniforms, lane_camera_rays,
 * vertex_draws) into vector_out, from camera_ray and rng_next4 into scalar_out. */
__kernel void lane_camera_draws(__global const Camera* camera, uint sample, uint seed,
                                uint dimension, __global float* vector_out,
                                __global float* scalar_out) {
    uint first = get_global_id(0) * LANES;
    uint width = (uint)camera->width;
    uintb pixel = (uintb)(first) + LANE_INDEX, samples = (uintb)(sample) + LANE_INDEX;
    floatb u[4];
    lane_uniforms(pixel, samples, 0u, seed, u);
    Ray rays[LANES];
    lane_camera_rays(camera, convert_floatb(pixel % width) + u[0],
                     convert_floatb(pixel / width) + u[1], u[2], u[3], LANES, rays);
    float4 drawn[LANES][2];
    vertex_draws(pixel, samples, dimension, seed, LANES, drawn);
    for (int k = 0; k < LANES; ++k) {
        uint i = first + (uint)k;
        __global float* v = vector_out + 14 * i;
        vstore3(rays[k].origin, 0, v);
        vstore3(rays[k].dir, 1, v);
        vstore4(drawn[k][0], 0, v + 6);
        vstore4(drawn[k][1], 1, v + 6);
        Rng rng = rng_make(i, sample + (uint)k, seed);
        float4 c = rng_next4(&rng);
        Ray r = camera_ray(camera, (float)(i % width) + c.x, (float)(i / width) + c.y, c.zw);
        rng.dimension = dimension;
        float4 d0 = rng_next4(&rng), d1 = rng_next4(&rng);
        __global float* s = scalar_out + 14 * i;
        vstore3(r.origin, 0, s);
        vstore3(r.dir, 1, s);
        vstore4(d0, 0, s + 6);
        vstore4(d1, 1, s + 6);
    }
}
#endif
