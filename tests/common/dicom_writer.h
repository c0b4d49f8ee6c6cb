#pragma once
// A minimal DICOM CT writer for tests: one Part-10 file per slice (explicit VR little endian,
// int16 pixels with rescale slope/intercept, position and orientation of each slice), enough
// for a reader of CT series to be tested without real scans.

#include <cstdint>
#include <cstdio>
#include <fstream>
#include <functional>
#include <string>
#include <vector>

namespace teesim::testing {

struct DicomSeries {
    int rows = 0, columns = 0, slices = 0;
    double rowSpacingMm = 1.0;     // between rows (along the column direction)
    double columnSpacingMm = 1.0;  // between columns (along the row direction)
    double sliceSpacingMm = 1.0;   // along row x column
    double position[3] = {0, 0, 0};              // LPS mm of slice 0's first pixel
    double orientation[6] = {1, 0, 0, 0, 1, 0};  // row direction, column direction (LPS)
    double slope = 1.0, intercept = -1024.0;
    // Stored pixel value of (column c, row r, slice s).
    std::function<int16_t(int c, int r, int s)> stored;
};

namespace dicom_detail {

inline void put16(std::string& b, uint16_t v) {
    b.push_back(char(v & 0xff));
    b.push_back(char(v >> 8));
}
inline void put32(std::string& b, uint32_t v) {
    put16(b, uint16_t(v & 0xffff));
    put16(b, uint16_t(v >> 16));
}
inline void element(std::string& b, uint16_t group, uint16_t elem, const char* vr, std::string value, char pad = ' ') {
    if (value.size() % 2) value.push_back(pad);
    put16(b, group);
    put16(b, elem);
    b.append(vr, 2);
    const std::string v(vr);
    if (v == "OB" || v == "OW" || v == "SQ" || v == "UN" || v == "UT") {
        put16(b, 0);
        put32(b, uint32_t(value.size()));
    } else {
        put16(b, uint16_t(value.size()));
    }
    b += value;
}
inline std::string us(uint16_t v) {
    std::string s;
    put16(s, v);
    return s;
}
inline std::string ds(const std::vector<double>& v) {
    std::string s;
    for (size_t i = 0; i < v.size(); ++i) {
        char buf[32];
        std::snprintf(buf, sizeof buf, "%.6g", v[i]);
        if (i) s.push_back('\\');
        s.append(buf);
    }
    return s;
}

} // namespace dicom_detail

// Writes dir/slice_NNN.dcm in the given file order (slice indices).
inline void writeDicomSeries(const std::string& dir, const DicomSeries& d, const std::vector<int>& fileOrder) {
    using namespace dicom_detail;
    const std::string ct = "1.2.840.10008.5.1.4.1.1.2", study = "1.2.826.0.1.3680043.9.7777.1", series = study + ".2";
    const double nrm[3] = {d.orientation[1] * d.orientation[5] - d.orientation[2] * d.orientation[4],
                           d.orientation[2] * d.orientation[3] - d.orientation[0] * d.orientation[5],
                           d.orientation[0] * d.orientation[4] - d.orientation[1] * d.orientation[3]};
    int fileIndex = 0;
    for (int s : fileOrder) {
        const std::string sop = series + "." + std::to_string(s + 1);
        std::string meta;
        element(meta, 0x0002, 0x0001, "OB", std::string("\0\1", 2));
        element(meta, 0x0002, 0x0002, "UI", ct, '\0');
        element(meta, 0x0002, 0x0003, "UI", sop, '\0');
        element(meta, 0x0002, 0x0010, "UI", "1.2.840.10008.1.2.1", '\0');
        std::string b(128, '\0');
        b += "DICM";
        element(b, 0x0002, 0x0000, "UL", [&] { std::string v; put32(v, uint32_t(meta.size())); return v; }());
        b += meta;
        element(b, 0x0008, 0x0016, "UI", ct, '\0');
        element(b, 0x0008, 0x0018, "UI", sop, '\0');
        element(b, 0x0008, 0x0060, "CS", "CT");
        element(b, 0x0018, 0x0050, "DS", ds({d.sliceSpacingMm}));
        element(b, 0x0020, 0x000D, "UI", study, '\0');
        element(b, 0x0020, 0x000E, "UI", series, '\0');
        element(b, 0x0020, 0x0013, "IS", std::to_string(s + 1));
        const double p[3] = {d.position[0] + s * d.sliceSpacingMm * nrm[0], d.position[1] + s * d.sliceSpacingMm * nrm[1],
                             d.position[2] + s * d.sliceSpacingMm * nrm[2]};
        element(b, 0x0020, 0x0032, "DS", ds({p[0], p[1], p[2]}));
        element(b, 0x0020, 0x0037, "DS",
                ds({d.orientation[0], d.orientation[1], d.orientation[2], d.orientation[3], d.orientation[4], d.orientation[5]}));
        element(b, 0x0020, 0x1041, "DS", ds({p[0] * nrm[0] + p[1] * nrm[1] + p[2] * nrm[2]}));
        element(b, 0x0028, 0x0002, "US", us(1));
        element(b, 0x0028, 0x0004, "CS", "MONOCHROME2");
        element(b, 0x0028, 0x0010, "US", us(uint16_t(d.rows)));
        element(b, 0x0028, 0x0011, "US", us(uint16_t(d.columns)));
        element(b, 0x0028, 0x0030, "DS", ds({d.rowSpacingMm, d.columnSpacingMm}));
        element(b, 0x0028, 0x0100, "US", us(16));
        element(b, 0x0028, 0x0101, "US", us(16));
        element(b, 0x0028, 0x0102, "US", us(15));
        element(b, 0x0028, 0x0103, "US", us(1));
        element(b, 0x0028, 0x1052, "DS", ds({d.intercept}));
        element(b, 0x0028, 0x1053, "DS", ds({d.slope}));
        std::string pixels;
        for (int r = 0; r < d.rows; ++r)
            for (int c = 0; c < d.columns; ++c) put16(pixels, uint16_t(d.stored(c, r, s)));
        element(b, 0x7FE0, 0x0010, "OW", pixels);
        char name[32];
        std::snprintf(name, sizeof name, "/slice_%03d.dcm", fileIndex++);
        std::ofstream(dir + name, std::ios::binary) << b;
    }
}

} // namespace teesim::testing
