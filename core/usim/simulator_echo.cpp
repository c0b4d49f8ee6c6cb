// The simulator's B-mode image (docs/ARCHITECTURE.md §4): each scan line's sub-rays traced
// through the patient's interfaces and the media between them (reflection, transmission,
// attenuation, shadowing, speckle, the CT's calcium), then the point-spread blur, the
// automatic TGC, electronic noise, log compression and the scan conversion to the sector.

#include "usim/simulator.h"

#include "common/rng.h"
#include "usim/simulator_internal.h"

#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <vector>

namespace teesim::usim {

using namespace sim_detail;

namespace {

// Fast log2 for positive normal floats (|error| < 1e-4): log compression of every polar sample.
inline float fastLog2(float x) {
    uint32_t bits;
    std::memcpy(&bits, &x, sizeof bits);
    const float e = static_cast<float>(static_cast<int>(bits >> 23) - 127);
    bits = (bits & 0x007FFFFFu) | 0x3F800000u;
    float m;
    std::memcpy(&m, &bits, sizeof m);
    const float p = -1.7417939f + (2.8212026f + (-1.4699568f + (0.44717955f - 0.056570851f * m) * m) * m) * m;
    return e + p;
}

inline float incidenceFactor(float cosInc) {
    float f = 1.0f;
    for (int i = 0; i < kIncidencePower; ++i) f *= cosInc;
    return f;
}
inline float dbToIntensity(float db) { return std::exp2(db * 0.33219281f); }  // 10^(dB/10)
inline float dbToAmplitude(float db) { return std::exp2(db * 0.16609640f); }  // 10^(dB/20)

// Nearest-voxel labels along a ray, the same rounding as LabelVolume::atWorld (lround) but
// without its libm calls; outside the volume: background.
struct VoxelRay {
    VoxelRay(const anatomy::LabelVolume& vol, const Vec3& org, const Vec3& dir)
        : v(vol.voxels.data()), nx(vol.dims.x()), ny(vol.dims.y()), nz(vol.dims.z()) {
        const Vec3 inv(1.0 / vol.spacingMm.x(), 1.0 / vol.spacingMm.y(), 1.0 / vol.spacingMm.z());
        o = (org - vol.originMm).cwiseProduct(inv);
        d = dir.cwiseProduct(inv);
    }
    uint8_t at(double t) const {
        const double x = o.x() + t * d.x(), y = o.y() + t * d.y(), z = o.z() + t * d.z();
        if (!(x > -0.5 && y > -0.5 && z > -0.5)) return anatomy::labels::kBackground;
        const int i = static_cast<int>(x + 0.5), j = static_cast<int>(y + 0.5), k = static_cast<int>(z + 0.5);
        if (i >= nx || j >= ny || k >= nz) return anatomy::labels::kBackground;
        return v[(static_cast<size_t>(k) * ny + j) * nx + i];
    }
    const uint8_t* v;
    int nx, ny, nz;
    Vec3 o, d;
};

} // namespace

namespace sim_detail {

// Per-thread scratch buffers, reused between frames.
struct Scratch {
    cv::Mat echo;               // [lines, samples] float, speckle amplitude (signed: scatterers interfere)
    cv::Mat iface;              // [lines, samples] float, specular interface intensity
    cv::Mat polar8;             // [lines, samples] uint8, log-compressed
    std::vector<float> tgcSum;  // [samples], sum over lines of the capped attenuation (dB)
    std::vector<float> gain;    // [samples], linear TGC gain
    std::vector<float> noise;   // [samples], the electronic noise's intensity after that gain
    std::vector<float> pieceT;  // medium pieces along a ray: start distance
    std::vector<uint8_t> pieceLabel;
    std::vector<float> pieceCos;// |cos| of the interface at the piece start (1 if implicit)
    std::vector<float> ctGain;  // [samples] scatter amplitude factor from the CT (< 0: calcium)
    std::vector<float> ctQ;     // [samples] extra one-way amplitude factor per sample (calcium's attenuation)
    std::vector<float> filterBuffer; // the point-spread filters' copy of a row or a band
};

Scratch& scratch() {
    thread_local Scratch s;
    return s;
}

// Everything one ray walk needs, fixed for a frame.
struct WalkParams {
    float dr = 0.0f;           // axial sample spacing, mm
    float depth = 0.0f;        // imaging depth, mm
    int samples = 0;
    float invCell = 0.0f;      // speckle cells per mm
    float ifScale = 0.0f;      // interface intensity per R cos^p A, incl. 1/K and the PSF peak
    float scatterAmpScale = 0.0f; // speckle amplitude scale, incl. PSF energy and 1/sqrt(rays)
};

} // namespace sim_detail

namespace {

// Medium pieces along one ray: media between interfaces (the label at each segment's
// midpoint); segments longer than kRefineStepMm are sampled piecewise and a label change
// inside is located by bisection, so boundaries without a mesh (soft tissue / outside the
// body) still change the medium.
void buildMedia(const anatomy::LabelVolume& vol, const Vec3& org, const Vec3& dir, const RayHit* hits, int nh,
                float depth, Scratch& s) {
    s.pieceT.clear();
    s.pieceLabel.clear();
    s.pieceCos.clear();
    const VoxelRay voxels(vol, org, dir);
    auto labelAt = [&](double t) { return voxels.at(t); };
    auto addPiece = [&](float t, uint8_t label, float cosInc) {
        if (!s.pieceLabel.empty() && s.pieceLabel.back() == label) return;
        s.pieceT.push_back(t);
        s.pieceLabel.push_back(label);
        s.pieceCos.push_back(cosInc);
    };
    float t0 = 0.0f, c0 = 1.0f;
    for (int h = 0; h <= nh; ++h) {
        const float t1 = h < nh ? std::min(hits[h].tMm, depth) : depth;
        const double len = t1 - t0;
        const int pieces = std::max(1, static_cast<int>(len / kRefineStepMm));
        double prevMid = t0;
        for (int p = 0; p < pieces; ++p) {
            const double mid = t0 + (p + 0.5) * len / pieces;
            const uint8_t label = labelAt(mid);
            if (p == 0) {
                addPiece(t0, label, c0);
            } else if (label != s.pieceLabel.back()) {
                // A boundary without a mesh between prevMid and mid: bisect to ~0.25 mm. Its
                // normal is unknown: take it as facing the beam.
                const uint8_t before = s.pieceLabel.back();
                double lo = prevMid, hi = mid;
                for (int it = 0; it < 5; ++it) {
                    const double m = 0.5 * (lo + hi);
                    (labelAt(m) == before ? lo : hi) = m;
                }
                addPiece(static_cast<float>(0.5 * (lo + hi)), label, 1.0f);
            }
            prevMid = mid;
        }
        if (h < nh) {
            t0 = t1;
            c0 = hits[h].cosIncidence;
        }
    }
}

WalkParams frameWalkParams(const SimulatorConfig& cfg, const FrameGeometry& geo, int speckleRays) {
    const SectorConfig& sc = cfg.sector;
    const EchoConfig& ec = cfg.echo;
    WalkParams wp;
    wp.dr = static_cast<float>(geo.drMm);
    wp.depth = static_cast<float>(sc.depthMm);
    wp.samples = geo.samples;
    // Scatterer cells: a fixed size for a given output size (so the speckle is anchored in the
    // patient), not below kSpeckleCellFraction of a pixel: the scan lines and samples must
    // sample several points per cell, or the speckle changes when the probe moves.
    wp.invCell = static_cast<float>(
        1.0 / std::max(kSpeckleCellMm5Mhz * 5.0 / sc.frequencyMhz, kSpeckleCellFraction * geo.layout.mmPerPixel));
    // An interface (continuous across lines) keeps its peak intensity through the blur. The
    // sub-rays of a line add their interface echoes incoherently: on an oblique surface they
    // hit at different depths and the echo spreads out and weakens.
    wp.ifScale = static_cast<float>(kInterfaceGain * ec.interfaceStrength / geo.axialPeak / ec.subRays);
    // Incoherent scatterers keep their mean intensity through the blur (the lateral kernels
    // have unit energy already).
    wp.scatterAmpScale = static_cast<float>(std::sqrt(ec.scatterStrength / (geo.axialEnergy * speckleRays)));
    return wp;
}

// Point-spread function: axial over the whole polar image, lateral per depth band.
void applyPointSpread(const FrameGeometry& geo, Scratch& s) {
    if (geo.kAxial.size() > 1) {
        filterRows(s.echo, geo.kAxial, s.filterBuffer);
        filterRows(s.iface, geo.kAxial, s.filterBuffer);
    }
    for (const auto& band : geo.bands) {
        if (band.kIface.size() <= 1) continue;
        filterColumns(s.echo, band.j0, band.j1, band.kEcho, s.filterBuffer);
        filterColumns(s.iface, band.j0, band.j1, band.kIface, s.filterBuffer);
    }
}

// The TGC pots' gain at a depth, a fraction of the sector's: linear between the bands' centres.
double tgcBandDb(const EchoConfig& ec, double depthFraction) {
    const double x = std::clamp(depthFraction * kTgcBands - 0.5, 0.0, double(kTgcBands - 1));
    const int b = std::min(int(x), kTgcBands - 2);
    const double t = x - b;
    return (1 - t) * ec.tgcBandsDb[size_t(b)] + t * ec.tgcBandsDb[size_t(b + 1)];
}

// Automatic TGC: per depth, the mean two-way attenuation over the lines (each capped at
// soft tissue's, so shadows do not blow up the gain) up to the receiver's range
// (kMaxAutoTgcDb: beyond it the far field darkens, sooner at a higher frequency), plus the
// user's dB/cm and pots. Gain beyond the receiver's range amplifies its input noise as much
// as the echoes: the electronic noise rises above its floor.
void automaticTgc(const EchoConfig& ec, const FrameGeometry& geo, Scratch& s) {
    const int nLines = geo.lines, nSamples = geo.samples;
    const bool pots = ec.tgcBandsDb != EchoConfig{}.tgcBandsDb;
    const float noiseLin = static_cast<float>(std::pow(10.0, kNoiseDb / 10.0));
    s.gain.resize(nSamples);
    s.noise.resize(nSamples);
    for (int j = 0; j < nSamples; ++j) {
        const double rMm = (j + 0.5) * geo.drMm;
        const double autoDb = std::min(double(s.tgcSum[j] / nLines), kMaxAutoTgcDb);
        double db = autoDb + ec.tgcDbPerCm * (rMm / 10.0);
        if (pots) db += tgcBandDb(ec, rMm / (geo.samples * geo.drMm));
        s.gain[j] = static_cast<float>(std::pow(10.0, db / 10.0));
        s.noise[j] = db > kMaxAutoTgcDb ? static_cast<float>(noiseLin * std::pow(10.0, (db - kMaxAutoTgcDb) / 10.0)) : noiseLin;
    }
}

// Scan conversion, output blur, sector mask.
cv::Mat scanConvert(const EchoConfig& ec, const FrameGeometry& geo, const cv::Mat& polar8, int width, int height) {
    cv::Mat bmode;
    cv::remap(polar8, bmode, geo.map1, geo.map2, cv::INTER_LINEAR, cv::BORDER_CONSTANT, cv::Scalar(0));
    const double outSigma = ec.blurSigmaPx * std::min(width, height) / 256.0;
    const int outKernel = oddKernel(outSigma);
    if (outKernel > 1)
        cv::GaussianBlur(bmode, bmode, cv::Size(outKernel, outKernel), outSigma, outSigma, cv::BORDER_REPLICATE);
    for (int y = 0; y < height; ++y) {
        uint8_t* row = bmode.ptr<uint8_t>(y);
        const auto [x0, x1] = geo.rowSpan[y];
        if (x0 >= x1) {
            std::memset(row, 0, width);
            continue;
        }
        std::memset(row, 0, x0);
        std::memset(row + x1, 0, width - x1);
    }
    return bmode;
}

} // namespace

cv::Mat Simulator::renderBmode(const probe::ImagePlane& plane, int width, int height, uint64_t seed) const {
    checkImageSize(width, height);
    const auto geo = m_impl->geometry(m_config, width, height);
    Scratch& s = scratch();
    m_impl->traceLines(m_config, *geo, plane, m_patient->labels(), s);
    applyPointSpread(*geo, s);
    automaticTgc(m_config.echo, *geo, s);
    m_impl->logCompress(m_config.echo, *geo, seed, s);
    return scanConvert(m_config.echo, *geo, s.polar8, width, height);
}

void Simulator::Impl::traceLines(const SimulatorConfig& cfg, const FrameGeometry& geo, const probe::ImagePlane& plane,
                                 const anatomy::LabelVolume& vol, Scratch& s) const {
    const EchoConfig& ec = cfg.echo;
    const int nLines = geo.lines, nSamples = geo.samples;
    s.echo.create(nLines, nSamples, CV_32FC1);
    s.echo.setTo(0.0f);
    s.iface.create(nLines, nSamples, CV_32FC1);
    s.iface.setTo(0.0f);
    s.tgcSum.assign(nSamples, 0.0f);

    const int K = ec.subRays;
    // Speckle over two elevation offsets; small outputs (pixels >= ~1 mm, far coarser than
    // the elevation offsets) use one, which saves a quarter of a 128x128 frame.
    const int speckleRays = std::min(K, geo.layout.mmPerPixel < kTwoSpeckleRaysBelowMmPerPx ? 2 : 1);
    const double beamAngleRad = beamAngleRadOf(cfg);
    const WalkParams wp = frameWalkParams(cfg, geo, speckleRays);

    const Vec3 ax = plane.axial(), lat = plane.lateral(), elev = plane.elevation();
    RayHit hits[kMaxHitsPerRay];
    for (int i = 0; i < nLines; ++i) {
        float* row = s.echo.ptr<float>(i);
        float* ifRow = s.iface.ptr<float>(i);
        for (int k = 0; k < K; ++k) {
            const size_t jk = static_cast<size_t>(i) * K + k;
            const double theta = geo.lineAngleRad[i] + geo.subLatFrac[jk] * beamAngleRad;
            const Vec3 dirD = std::cos(theta) * ax + std::sin(theta) * lat;
            const Vec3 orgD = plane.originMm + (geo.subElevFrac[jk] * ec.elevationThicknessMm) * elev;
            const float org[3] = {float(orgD.x()), float(orgD.y()), float(orgD.z())};
            const float dir[3] = {float(dirD.x()), float(dirD.y()), float(dirD.z())};
            const int nh = scene->traceAll(org, dir, wp.depth, kMergeMm, hits, kMaxHitsPerRay);
            buildMedia(vol, orgD, dirD, hits, nh, wp.depth, s);
            walkRay(wp, org, dir, s, row, ifRow, k < speckleRays, k == 0);
        }
    }
}

void Simulator::Impl::logCompress(const EchoConfig& ec, const FrameGeometry& geo, uint64_t seed, Scratch& s) const {
    const int nLines = geo.lines, nSamples = geo.samples;
    s.polar8.create(nLines, nSamples, CV_8UC1);
    const float* noiseData = noise->data();
    const float a = static_cast<float>(255.0 * 10.0 * std::log10(2.0) / ec.dynamicRangeDb);
    const float b = static_cast<float>(255.0 * (ec.gainDb - (kWhiteDb - ec.dynamicRangeDb)) / ec.dynamicRangeDb);
    const auto seedLo = static_cast<int32_t>(seed & 0xFFFFFFFFu);
    const auto seedHi = static_cast<int32_t>(seed >> 32);
    for (int i = 0; i < nLines; ++i) {
        const float* e = s.echo.ptr<float>(i);
        const float* f = s.iface.ptr<float>(i);
        uint8_t* o = s.polar8.ptr<uint8_t>(i);
        const uint32_t off = hash3(i, seedLo, seedHi, 0x0e1ec7u);
        const float* gain = s.gain.data();
        const float* noiseLevel = s.noise.data();
        // In runs over which the noise table does not wrap: plain loops the compiler vectorises.
        for (int j0 = 0; j0 < nSamples;) {
            const uint32_t start = (off + static_cast<uint32_t>(j0)) & NoiseTable::kMask;
            const int j1 = j0 + std::min(nSamples - j0, static_cast<int>(NoiseTable::kSize - start));
            const float* nz = noiseData + start - j0;
            for (int j = j0; j < j1; ++j) {
                const float x = (e[j] * e[j] + f[j]) * gain[j] + noiseLevel[j] * nz[j];
                const float v = x < 1e-30f ? 1e-30f : x;  // selects, not branches: the loop vectorises
                const float pix = a * fastLog2(v) + b;
                const float lo = pix < 0.0f ? 0.0f : pix;
                o[j] = static_cast<uint8_t>((lo > 255.0f ? 255.0f : lo) + 0.5f); // 255.5 truncates to 255
            }
            j0 = j1;
        }
    }
}

// One ray through its medium pieces: interface echoes, transmission loss, attenuation,
// speckle (signed amplitudes), and the attenuation the TGC compensates.
void Simulator::Impl::walkRay(const WalkParams& wp, const float org[3], const float dir[3], Scratch& s, float* row,
                              float* ifRow, bool doSpeckle, bool doTgc) const {
    const float dr = wp.dr;
    const int nSamples = wp.samples;

    float A = 1.0f;      // two-way intensity factor (transmission x attenuation) at t
    float attDb = 0.0f;  // two-way attenuation by the media (dB) at t, for the TGC
    int jNext = 0;       // next sample not yet walked
    const size_t nPieces = s.pieceLabel.size();
    for (size_t p = 0; p < nPieces && A > 0.0f; ++p) {
        const uint8_t m = s.pieceLabel[p];
        const float ta = s.pieceT[p];
        const float tb = p + 1 < nPieces ? s.pieceT[p + 1] : wp.depth;
        if (p > 0) {
            const float R = interfaceEcho(wp, s, p, A, ifRow);
            if (R > 0.0f) A *= (1.0f - R);
        }
        // Samples with their centre in [ta, tb).
        const int jEnd = std::min(nSamples, static_cast<int>(std::ceil(tb / dr - 0.5f)));
        const float kAtt = attDbPerMm[m];
        float ctDb = 0.0f;  // calcium's extra two-way attenuation in this piece, dB
        if (hu && jNext < jEnd) ctDb = ctAlongPiece(m, org, dir, dr, jNext, jEnd, s);
        if (jNext < jEnd) {
            if (doTgc) {
                for (int j = jNext; j < jEnd; ++j) {
                    const float r = (j + 0.5f) * dr;
                    s.tgcSum[j] += std::min(attDb + kAtt * (r - ta), tgcCapDbPerMm * r);
                }
            }
            if (doSpeckle) speckleAlongPiece(wp, org, dir, s, m, jNext, jEnd, ta, A, row);
            jNext = jEnd;
        }
        A *= dbToIntensity(-kAtt * (tb - ta) - ctDb);
        attDb += kAtt * (tb - ta);
        if (A < kDeadIntensity) A = 0.0f;
    }
    // A shadowed tail counts as fully attenuated soft tissue for the TGC.
    if (doTgc)
        for (int j = jNext; j < nSamples; ++j) s.tgcSum[j] += tgcCapDbPerMm * (j + 0.5f) * dr;
}

float Simulator::Impl::interfaceEcho(const WalkParams& wp, const Scratch& s, size_t p, float A, float* ifRow) const {
    const uint8_t m = s.pieceLabel[p];
    const uint8_t prev = s.pieceLabel[p - 1];
    const float z1 = impedance[prev], z2 = impedance[m];
    float R = (z1 + z2) > 0.0f ? (z1 - z2) / (z1 + z2) : 0.0f;
    R *= R;
    if (hard[m] && m != prev) R = std::max(R, static_cast<float>(kHardReflection));
    if (R > 0.0f) {
        // Specular echo: R scaled by the incidence, received through everything in front.
        const float c = s.pieceCos[p];
        const float v = wp.ifScale * R * incidenceFactor(c) * A;
        const float sPos = s.pieceT[p] / wp.dr - 0.5f;
        const int j0 = static_cast<int>(std::floor(sPos));
        const float fr = sPos - j0;
        if (j0 >= 0 && j0 < wp.samples) ifRow[j0] += v * (1.0f - fr);
        if (j0 + 1 >= 0 && j0 + 1 < wp.samples) ifRow[j0 + 1] += v * fr;
    }
    return R;
}

void Simulator::Impl::speckleAlongPiece(const WalkParams& wp, const float org[3], const float dir[3], const Scratch& s,
                                        uint8_t m, int j0, int j1, float ta, float A, float* row) const {
    const float dr = wp.dr;
    const float kAtt = attDbPerMm[m];
    const int thr = scatterThreshold[m];
    const float r0 = (j0 + 0.5f) * dr;
    // Amplitude ~ sqrt(intensity factor): decays by 10^(-dB/20) per sample.
    float ampA = std::sqrt(A) * dbToAmplitude(-kAtt * (r0 - ta));
    if (!(thr > 0 && ampA * ampA > kDeadIntensity)) return;
    const uint16_t* field = speckle->data();
    const float qa = dbToAmplitude(-kAtt * dr);
    const float mu0 = scatterMean[m] * wp.scatterAmpScale;
    const float sg = scatterSpread[m] * SpeckleField::kGaussianScale * wp.scatterAmpScale;
    const float muCa = kCalciumScatterMean * wp.scatterAmpScale;
    const float cs = wp.invCell;
    // Samples [ja, jb) from the speckle cell (cx0, cy0, cz0), one step (sx, sy, sz) per sample.
    auto run = [&](float cx0, float cy0, float cz0, float sx, float sy, float sz, int ja, int jb) {
        // The n-th sample's cell. The field (4 MB) is mostly out of cache: the cell a few samples
        // ahead is fetched meanwhile.
        auto cellAt = [&](int n) -> uint32_t {
            const int na = n + kSpecklePrefetchSamples;
            __builtin_prefetch(field + SpeckleField::index(static_cast<int>(cx0 + na * sx), static_cast<int>(cy0 + na * sy),
                                                           static_cast<int>(cz0 + na * sz)));
            return field[SpeckleField::index(static_cast<int>(cx0 + n * sx), static_cast<int>(cy0 + n * sy), static_cast<int>(cz0 + n * sz))];
        };
        if (!hu) {
            for (int j = ja, n = 0; j < jb; ++j, ++n) {
                const uint32_t cell = cellAt(n);
                const float amp = mu0 + sg * static_cast<float>(static_cast<int8_t>(cell & 0xFFu));
                const float signedAmp = (cell & 0x100u) ? -amp : amp;
                row[j] += (static_cast<int>(cell >> 9) < thr ? signedAmp : 0.0f) * ampA;
                ampA *= qa;
            }
            return;
        }
        // With a CT: the tissue's scattering scaled by its local density; calcium
        // scatters wherever it is, brightly, and attenuates what lies behind it.
        for (int j = ja, n = 0; j < jb; ++j, ++n) {
            const uint32_t cell = cellAt(n);
            const float g = s.ctGain[j];
            const float tissueAmp = mu0 + sg * static_cast<float>(static_cast<int8_t>(cell & 0xFFu));
            const float amp = g < 0.0f ? muCa + (tissueAmp - mu0) : tissueAmp * g;
            const float signedAmp = (cell & 0x100u) ? -amp : amp;
            row[j] += (g < 0.0f || static_cast<int>(cell >> 9) < thr ? signedAmp : 0.0f) * ampA;
            ampA *= qa * s.ctQ[j];
        }
    };
    if (!anchor) {
        run((org[0] + r0 * dir[0]) * cs + kCellOffset, (org[1] + r0 * dir[1]) * cs + kCellOffset, (org[2] + r0 * dir[2]) * cs + kCellOffset,
            dir[0] * dr * cs, dir[1] * dr * cs, dir[2] * dr * cs, j0, j1);
        return;
    }
    // A beating heart: the cells of the tissue's end-diastolic points (TissueAnchor), taken at
    // chunk ends a few mm apart and stepped linearly in between.
    const int chunk = std::max(1, static_cast<int>(kAnchorChunkMm / dr));
    auto edCell = [&](int j, float c[3]) {
        const float r = (j + 0.5f) * dr;
        const float p[3] = {org[0] + r * dir[0], org[1] + r * dir[1], org[2] + r * dir[2]};
        anchor->map(p, c);
        for (int a = 0; a < 3; ++a) c[a] = c[a] * cs + kCellOffset;
    };
    float ca[3], cb[3];
    edCell(j0, ca);
    for (int ja = j0; ja < j1; ja += chunk) {
        const int jb = std::min(j1, ja + chunk);
        edCell(jb, cb);
        const float inv = 1.0f / static_cast<float>(jb - ja);
        run(ca[0], ca[1], ca[2], (cb[0] - ca[0]) * inv, (cb[1] - ca[1]) * inv, (cb[2] - ca[2]) * inv, ja, jb);
        std::copy(cb, cb + 3, ca);
    }
}

int16_t Simulator::Impl::huAt(float x, float y, float z) const {
    const anatomy::LabelVolume& v = *volume;
    const int i = static_cast<int>(std::lround((x - v.originMm.x()) / v.spacingMm.x()));
    const int j = static_cast<int>(std::lround((y - v.originMm.y()) / v.spacingMm.y()));
    const int k = static_cast<int>(std::lround((z - v.originMm.z()) / v.spacingMm.z()));
    return v.inside(i, j, k) ? hu[v.index(i, j, k)] : static_cast<int16_t>(typicalHu[0]);
}

float Simulator::Impl::ctAlongPiece(uint8_t m, const float org[3], const float dir[3], float dr, int j0, int j1, Scratch& s) const {
    if (static_cast<int>(s.ctGain.size()) < j1) {
        s.ctGain.resize(static_cast<size_t>(j1));
        s.ctQ.resize(static_cast<size_t>(j1));
    }
    const float calciumQ = dbToAmplitude(-calciumAttDbPerMm * dr);
    float db = 0.0f;
    for (int j = j0; j < j1; ++j) {
        const float r = (j + 0.5f) * dr;
        const int h = huAt(org[0] + r * dir[0], org[1] + r * dir[1], org[2] + r * dir[2]);
        if (!hard[m] && h >= kCalciumHu) {
            s.ctGain[j] = -1.0f;
            s.ctQ[j] = calciumQ;
            db += calciumAttDbPerMm * dr;
        } else {
            s.ctGain[j] = bloodPool[m] ? 1.0f
                                       : std::clamp(std::exp((static_cast<float>(h) - typicalHu[m]) / kHuPerScatterEFold), kMinHuGain, kMaxHuGain);
            s.ctQ[j] = 1.0f;
        }
    }
    return db;
}

} // namespace teesim::usim
