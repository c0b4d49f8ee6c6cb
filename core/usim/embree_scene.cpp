#include "usim/embree_scene.h"

#include "common/error.h"

#include <embree3/rtcore.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>

namespace teesim::usim {

namespace {

constexpr int kMaxRawHits = 256;  // raw crossings collected per ray (before merging)

struct RawHit {
    float t;
    float cosIncidence;
};

// Embree's intersect context extended with the hit list the filter function fills.
struct CollectContext {
    RTCIntersectContext context;  // must be first: Embree hands us a pointer to it
    RawHit* hits;
    int count;
    int capacity;
};

void recordHit(CollectContext& c, float t, float cosInc) {
    if (c.count < c.capacity) {
        c.hits[c.count++] = {t, cosInc};
        return;
    }
    // Full: keep the nearest crossings (replace the farthest if this one is nearer).
    int far = 0;
    for (int i = 1; i < c.count; ++i)
        if (c.hits[i].t > c.hits[far].t) far = i;
    if (t < c.hits[far].t) c.hits[far] = {t, cosInc};
}

float incidenceCos(const float dir[3], float nx, float ny, float nz) {
    const float len = std::sqrt(nx * nx + ny * ny + nz * nz);
    if (!(len > 0.0f)) return 1.0f;
    return std::min(1.0f, std::abs(dir[0] * nx + dir[1] * ny + dir[2] * nz) / len);
}

// Intersection filter: records every candidate crossing and rejects it, so a single
// traversal visits all surfaces along the ray.
void collectAllFilter(const RTCFilterFunctionNArguments* args) {
    if (args->N != 1 || !args->valid[0]) return;
    auto* ctx = reinterpret_cast<CollectContext*>(args->context);
    const RTCRay* ray = reinterpret_cast<const RTCRay*>(args->ray);
    const RTCHit* hit = reinterpret_cast<const RTCHit*>(args->hit);
    const float dir[3] = {ray->dir_x, ray->dir_y, ray->dir_z};
    recordHit(*ctx, ray->tfar, incidenceCos(dir, hit->Ng_x, hit->Ng_y, hit->Ng_z));
    args->valid[0] = 0;
}

void deviceErrorCallback(void* userPtr, RTCError code, const char* message) {
    static_cast<EmbreeScene*>(userPtr)->reportError(static_cast<int>(code), message);
}

} // namespace

struct EmbreeScene::Handles {
    RTCDevice device = nullptr;
    RTCScene scene = nullptr;
};

void EmbreeScene::reportError(int code, const char* message) {
    std::fprintf(stderr, "usim: Embree error %d: %s\n", code, message ? message : "(no message)");
    std::lock_guard<std::mutex> lock(m_errorMutex);
    if (m_firstError.empty())
        m_firstError = "Embree error " + std::to_string(code) + ": " + (message ? message : "(no message)");
}

void EmbreeScene::throwIfError(const char* what) {
    std::string msg;
    {
        std::lock_guard<std::mutex> lock(m_errorMutex);
        msg = m_firstError;
    }
    if (!msg.empty()) throw Error(std::string("building the ultrasound scene (") + what + "): " + msg);
}

EmbreeScene::EmbreeScene(const std::vector<anatomy::TriangleMesh>& meshes, SceneQuality quality, std::shared_ptr<const EmbreeScene> under)
    : m_h(std::make_unique<Handles>()), m_under(std::move(under)) {
    m_h->device = rtcNewDevice(nullptr);
    if (!m_h->device)
        throw Error("building the ultrasound scene: rtcNewDevice failed (error " +
                    std::to_string(static_cast<int>(rtcGetDeviceError(nullptr))) + ")");
    rtcSetDeviceErrorFunction(m_h->device, deviceErrorCallback, this);
    m_useFilter = rtcGetDeviceProperty(m_h->device, RTC_DEVICE_PROPERTY_FILTER_FUNCTION_SUPPORTED) != 0;

    // From here on, the destructor must run on a throw: release in the catch.
    try {
        m_h->scene = rtcNewScene(m_h->device);
        throwIfError("rtcNewScene");
        rtcSetSceneBuildQuality(m_h->scene, quality == SceneQuality::High ? RTC_BUILD_QUALITY_HIGH : RTC_BUILD_QUALITY_MEDIUM);
        for (size_t mi = 0; mi < meshes.size(); ++mi) {
            const auto& mesh = meshes[mi];
            if (mesh.triangles.empty() || mesh.verticesMm.empty()) continue;
            const auto nv = static_cast<int64_t>(mesh.verticesMm.size());
            for (const auto& tri : mesh.triangles)
                for (int c = 0; c < 3; ++c)
                    if (tri[c] < 0 || tri[c] >= nv)
                        throw Error("ultrasound scene: mesh " + std::to_string(mi) + " (label " +
                                    std::to_string(mesh.label) + ") has a triangle index " +
                                    std::to_string(tri[c]) + " outside its " + std::to_string(nv) +
                                    " vertices");
            RTCGeometry geom = rtcNewGeometry(m_h->device, RTC_GEOMETRY_TYPE_TRIANGLE);
            throwIfError("rtcNewGeometry");
            auto* v = static_cast<float*>(rtcSetNewGeometryBuffer(geom, RTC_BUFFER_TYPE_VERTEX, 0,
                                                                  RTC_FORMAT_FLOAT3, 3 * sizeof(float),
                                                                  mesh.verticesMm.size()));
            auto* idx = static_cast<unsigned*>(rtcSetNewGeometryBuffer(geom, RTC_BUFFER_TYPE_INDEX, 0,
                                                                       RTC_FORMAT_UINT3, 3 * sizeof(unsigned),
                                                                       mesh.triangles.size()));
            if (!v || !idx) {
                rtcReleaseGeometry(geom);
                throwIfError("rtcSetNewGeometryBuffer");
                throw Error("ultrasound scene: cannot allocate the buffers of mesh " + std::to_string(mi));
            }
            for (size_t i = 0; i < mesh.verticesMm.size(); ++i) {
                v[3 * i + 0] = mesh.verticesMm[i].x();
                v[3 * i + 1] = mesh.verticesMm[i].y();
                v[3 * i + 2] = mesh.verticesMm[i].z();
            }
            for (size_t i = 0; i < mesh.triangles.size(); ++i)
                for (int c = 0; c < 3; ++c) idx[3 * i + c] = static_cast<unsigned>(mesh.triangles[i][c]);
            if (m_useFilter) rtcSetGeometryIntersectFilterFunction(geom, collectAllFilter);
            rtcCommitGeometry(geom);
            rtcAttachGeometry(m_h->scene, geom);
            rtcReleaseGeometry(geom);
            throwIfError("mesh geometry");
            m_triangles += static_cast<int>(mesh.triangles.size());
        }
        rtcCommitScene(m_h->scene);
        throwIfError("rtcCommitScene");
    } catch (...) {
        if (m_h->scene) rtcReleaseScene(m_h->scene);
        rtcReleaseDevice(m_h->device);
        throw;
    }
}

EmbreeScene::~EmbreeScene() {
    if (m_h->scene) rtcReleaseScene(m_h->scene);
    if (m_h->device) rtcReleaseDevice(m_h->device);
}

void EmbreeScene::collect(void* context, const float org[3], const float dir[3], float tMaxMm) const {
    if (m_under) m_under->collect(context, org, dir, tMaxMm);
    auto& ctx = *static_cast<CollectContext*>(context);
    RTCRayHit rh;
    auto setRay = [&](float tnear) {
        rh.ray.org_x = org[0];
        rh.ray.org_y = org[1];
        rh.ray.org_z = org[2];
        rh.ray.dir_x = dir[0];
        rh.ray.dir_y = dir[1];
        rh.ray.dir_z = dir[2];
        rh.ray.tnear = tnear;
        rh.ray.tfar = tMaxMm;
        rh.ray.time = 0.0f;
        rh.ray.mask = 0xFFFFFFFFu;
        rh.ray.id = 0;
        rh.ray.flags = 0;
        rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
        rh.hit.instID[0] = RTC_INVALID_GEOMETRY_ID;
    };
    if (m_useFilter) {
        setRay(0.0f);
        rtcIntersect1(m_h->scene, &ctx.context, &rh);
        return;
    }
    // No filter support in this Embree build: restart just beyond each hit.
    float tnear = 0.0f;
    while (ctx.count < ctx.capacity) {
        setRay(tnear);
        rtcIntersect1(m_h->scene, &ctx.context, &rh);
        if (rh.hit.geomID == RTC_INVALID_GEOMETRY_ID) break;
        recordHit(ctx, rh.ray.tfar, incidenceCos(dir, rh.hit.Ng_x, rh.hit.Ng_y, rh.hit.Ng_z));
        tnear = rh.ray.tfar + 1e-3f;
    }
}

int EmbreeScene::traceAll(const float org[3], const float dir[3], float tMaxMm, float mergeMm,
                          RayHit* out, int capacity) const {
    RawHit raw[kMaxRawHits];
    CollectContext ctx;
    rtcInitIntersectContext(&ctx.context);
    ctx.hits = raw;
    ctx.count = 0;
    ctx.capacity = kMaxRawHits;
    collect(&ctx, org, dir, tMaxMm);

    // Sort (few hits: insertion sort) and merge crossings closer than mergeMm.
    const int n = ctx.count;
    for (int i = 1; i < n; ++i) {
        const RawHit h = raw[i];
        int j = i - 1;
        while (j >= 0 && (raw[j].t > h.t || (raw[j].t == h.t && raw[j].cosIncidence < h.cosIncidence))) {
            raw[j + 1] = raw[j];
            --j;
        }
        raw[j + 1] = h;
    }
    int m = 0;
    float last = -std::numeric_limits<float>::infinity();
    for (int i = 0; i < n && m < capacity; ++i) {
        if (raw[i].t - last < mergeMm) continue;
        out[m++] = {raw[i].t, raw[i].cosIncidence};
        last = raw[i].t;
    }
    return m;
}

} // namespace teesim::usim
