#include "usim/tissue_anchor.h"

#include "common/error.h"

#include <algorithm>
#include <cmath>

namespace teesim::usim {

TissueAnchor::TissueAnchor(const Vec3& loMm, const Vec3& hiMm, double spacingMm,
                           const std::function<Vec3(const Vec3&, const Vec3&)>& edPointNear) {
    if (!(spacingMm > 0) || !(hiMm.array() >= loMm.array()).all()) throw Error("TissueAnchor: an empty box or a bad spacing");
    m_inv = float(1.0 / spacingMm);
    for (int a = 0; a < 3; ++a) {
        m_origin[a] = float(loMm[a]);
        m_n[a] = std::max(2, int(std::ceil((hiMm[a] - loMm[a]) / spacingMm)) + 1);  // a flat box still has two layers of nodes
    }
    m_ed.resize(size_t(m_n[0]) * m_n[1] * m_n[2] * 3);
    size_t i = 0;
    for (int z = 0; z < m_n[2]; ++z)
        for (int y = 0; y < m_n[1]; ++y)
            for (int x = 0, row = 0; x < m_n[0]; ++x) {
                const Vec3 q = loMm + spacingMm * Vec3(x, y, z);
                const Vec3 guess = row++ == 0 ? q : Vec3(m_ed[i - 3], m_ed[i - 2], m_ed[i - 1]) + spacingMm * Vec3(1, 0, 0);
                const Vec3 e = edPointNear(q, guess);
                for (int a = 0; a < 3; ++a) m_ed[i++] = float(e[a]);
            }
}

bool TissueAnchor::covers(const float p[3]) const {
    for (int a = 0; a < 3; ++a) {
        const float u = (p[a] - m_origin[a]) * m_inv;
        if (!(u >= 0.0f && u <= float(m_n[a] - 1))) return false;
    }
    return true;
}

void TissueAnchor::map(const float p[3], float ed[3]) const {
    float f[3];
    int i[3];
    for (int a = 0; a < 3; ++a) {
        const float u = (p[a] - m_origin[a]) * m_inv;
        if (!(u >= 0.0f && u <= float(m_n[a] - 1))) {
            ed[0] = p[0], ed[1] = p[1], ed[2] = p[2];
            return;
        }
        i[a] = std::min(int(u), m_n[a] - 2);
        f[a] = u - float(i[a]);
    }
    const size_t sx = 3, sy = 3 * size_t(m_n[0]), sz = sy * size_t(m_n[1]);
    const float* c = m_ed.data() + i[0] * sx + i[1] * sy + i[2] * sz;
    for (int a = 0; a < 3; ++a) {
        const float c00 = c[a] + f[0] * (c[sx + a] - c[a]);
        const float c10 = c[sy + a] + f[0] * (c[sy + sx + a] - c[sy + a]);
        const float c01 = c[sz + a] + f[0] * (c[sz + sx + a] - c[sz + a]);
        const float c11 = c[sz + sy + a] + f[0] * (c[sz + sy + sx + a] - c[sz + sy + a]);
        const float c0 = c00 + f[1] * (c10 - c00), c1 = c01 + f[1] * (c11 - c01);
        ed[a] = c0 + f[2] * (c1 - c0);
    }
}

} // namespace teesim::usim
