// The trainer's echo machine knobs: depth, sector width, transmit frequency, gain, dynamic range
// and the eight TGC pots, on the side panel's Imaging tab and on keys; the values in the live
// image's header as a machine shows them (docs/ARCHITECTURE.md §4). The live image (still or
// beating) renders with them; the guidance's observations keep the model's own settings.
#include "ui/trainer_window.h"

#include "ui/mmode_strip.h"
#include "ui/sector_view.h"
#include "ui/trainer_window_internal.h"
#include "usim/beating_heart.h"

#include <QCheckBox>
#include <QComboBox>
#include <QStatusBar>
#include <QFormLayout>
#include <QHBoxLayout>
#include <QLabel>
#include <QPushButton>
#include <QSlider>
#include <QVBoxLayout>
#include <QtMath>

#include <algorithm>
#include <cmath>

namespace teesim::ui {

using namespace trainer_detail;

namespace {
constexpr double kGainStepDb = 2, kDynamicRangeStepDb = 5;
constexpr double kZoomKeyStep = 1.5;  // + / − zoom the live image by this factor
constexpr int kTgcSliderHeightPx = 90, kTgcSliderMaxHeightPx = 150;  // the pots' travel on screen

QSlider* knobSlider(Qt::Orientation o, double lo, double hi, double step, const char* name, QWidget* parent) {
    auto* s = new QSlider(o, parent);
    s->setObjectName(name);
    s->setRange(int(lo), int(hi));
    s->setSingleStep(int(step));
    s->setPageStep(int(step));
    s->setFocusPolicy(Qt::NoFocus);  // the keys stay the images' (the probe, the knobs' own keys)
    return s;
}
} // namespace

// The Imaging tab, its controls at the bank's settings (the live view exists already).
QWidget* TrainerWindow::buildImagingControls(QWidget* parent) {
    namespace k = usim::knobs;
    auto* page = new QWidget(parent);
    auto* column = new QVBoxLayout(page);
    auto* form = new QFormLayout();
    column->addLayout(form);
    column->addStretch(1);  // the rows keep their heights; the free space stays below them
    ImagingControls& c = m_knobs;
    auto row = [&](const QString& label, QWidget* control, QLabel*& value) {
        auto* line = new QHBoxLayout();
        value = new QLabel(page);
        value->setMinimumWidth(64);
        line->addWidget(control, 1);
        line->addWidget(value);
        form->addRow(label, line);
    };
    c.depth = knobSlider(Qt::Horizontal, k::kMinDepthMm, k::kMaxDepthMm, k::kDepthStepMm, "imaging_depth", page);
    row(QStringLiteral("Depth (PgUp/PgDn)"), c.depth, c.depthValue);
    c.sector = knobSlider(Qt::Horizontal, k::kMinSectorDeg, k::kMaxSectorDeg, k::kSectorStepDeg, "imaging_sector", page);
    row(QStringLiteral("Sector width (, / .)"), c.sector, c.sectorValue);
    c.frequency = new QComboBox(page);
    c.frequency->setObjectName("imaging_frequency");
    c.frequency->setFocusPolicy(Qt::NoFocus);
    for (double f : k::kFrequenciesMhz) c.frequency->addItem(QStringLiteral("%1 MHz").arg(f), f);
    form->addRow(QStringLiteral("Frequency (T)"), c.frequency);
    c.gain = knobSlider(Qt::Horizontal, k::kMinGainDb, k::kMaxGainDb, kGainStepDb, "imaging_gain", page);
    row(QStringLiteral("Gain (↑/↓)"), c.gain, c.gainValue);
    c.dynamicRange = knobSlider(Qt::Horizontal, k::kMinDynamicRangeDb, k::kMaxDynamicRangeDb, kDynamicRangeStepDb, "imaging_dynamic_range", page);
    row(QStringLiteral("Dynamic range ([ / ])"), c.dynamicRange, c.dynamicRangeValue);
    auto* pots = new QHBoxLayout();
    for (int b = 0; b < usim::kTgcBands; ++b) {
        const std::string name = "imaging_tgc_" + std::to_string(b);
        QSlider* pot = knobSlider(Qt::Vertical, -usim::kMaxTgcBandDb, usim::kMaxTgcBandDb, 1, name.c_str(), page);
        pot->setObjectName(QString::fromStdString(name));
        pot->setMinimumHeight(kTgcSliderHeightPx);
        pot->setMaximumHeight(kTgcSliderMaxHeightPx);
        pot->setToolTip(QStringLiteral("TGC at %1–%2 of the depth").arg(b).arg(b + 1) + QStringLiteral(" eighths"));
        c.tgc[size_t(b)] = pot;
        pots->addWidget(pot);
    }
    form->addRow(QStringLiteral("TGC (near → far)"), pots);
    c.frameRate = new QLabel(page);
    form->addRow(QStringLiteral("Frame rate"), c.frameRate);
    buildMeasurementControls(form, page);
    auto* reset = new QPushButton(QStringLiteral("Reset the knobs"), page);
    reset->setObjectName("imaging_reset");
    reset->setFocusPolicy(Qt::NoFocus);
    form->addRow(reset);


    connectKnobs();
    connect(reset, &QPushButton::clicked, this, [this] { setImaging(m_bank->simulatorConfig()); });
    m_imaging = m_bank->simulatorConfig();
    syncImagingControls();
    return page;
}

// Each knob's control sets its knob; the others keep theirs.
void TrainerWindow::connectKnobs() {
    ImagingControls& c = m_knobs;
    auto onSlider = [this](QSlider* s, auto apply) {
        connect(s, &QSlider::valueChanged, this, [this, apply](int v) {
            usim::SimulatorConfig cfg = m_imaging;
            apply(cfg, double(v));
            setImaging(cfg);
        });
    };
    onSlider(c.depth, [](usim::SimulatorConfig& cfg, double v) { cfg.sector.depthMm = v; });
    onSlider(c.sector, [](usim::SimulatorConfig& cfg, double v) { cfg.sector.sectorAngleDeg = v; });
    onSlider(c.gain, [](usim::SimulatorConfig& cfg, double v) { cfg.echo.gainDb = v; });
    onSlider(c.dynamicRange, [](usim::SimulatorConfig& cfg, double v) { cfg.echo.dynamicRangeDb = v; });
    for (int b = 0; b < usim::kTgcBands; ++b)
        onSlider(c.tgc[size_t(b)], [b](usim::SimulatorConfig& cfg, double v) { cfg.echo.tgcBandsDb[size_t(b)] = v; });
    connect(c.frequency, &QComboBox::currentIndexChanged, this, [this](int i) {
        if (i < 0) return;
        usim::SimulatorConfig cfg = m_imaging;
        cfg.sector.frequencyMhz = m_knobs.frequency->itemData(i).toDouble();
        setImaging(cfg);
    });
}

void TrainerWindow::setImaging(const usim::SimulatorConfig& config) {
    // (The bank's own settings are the reset's, even where a model was trained outside the knobs.)
    if (config.toJson() != m_bank->simulatorConfig().toJson()) usim::knobs::check(config, "imaging");
    const bool changed = config.toJson() != m_imaging.toJson();
    m_imaging = config;
    syncImagingControls();
    if (!changed) return;
    ++m_imagingGeneration;
    refreshImagingSimulators();
    if (m_c.patient()) requestRender();
}

void TrainerWindow::syncImagingControls() {
    const usim::SimulatorConfig& cfg = m_imaging;
    ImagingControls& c = m_knobs;
    auto set = [](QSlider* s, double v) {
        const QSignalBlocker block(s);
        s->setValue(int(std::lround(v)));
    };
    set(c.depth, cfg.sector.depthMm);
    set(c.sector, cfg.sector.sectorAngleDeg);
    set(c.gain, cfg.echo.gainDb);
    set(c.dynamicRange, cfg.echo.dynamicRangeDb);
    for (int b = 0; b < usim::kTgcBands; ++b) set(c.tgc[size_t(b)], cfg.echo.tgcBandsDb[size_t(b)]);
    {
        const QSignalBlocker block(c.frequency);
        c.frequency->setCurrentIndex(c.frequency->findData(cfg.sector.frequencyMhz));
    }
    c.depthValue->setText(QStringLiteral("%1 cm").arg(cfg.sector.depthMm / 10.0, 0, 'f', 1));
    c.sectorValue->setText(QStringLiteral("%1°").arg(cfg.sector.sectorAngleDeg));
    c.gainValue->setText(QStringLiteral("%1 dB").arg(cfg.echo.gainDb));
    c.dynamicRangeValue->setText(QStringLiteral("%1 dB").arg(cfg.echo.dynamicRangeDb));
    c.frameRate->setText(QStringLiteral("%1 Hz (the sector's lines at this depth)").arg(cfg.sector.frameRateHz(), 0, 'f', 0));
    m_live->setHeader(imagingHeader());
    recordImaging();
}

void TrainerWindow::recordImaging() {
    Json record = usim::knobs::record(m_imaging);  // what a task's attempt stores; the zoom when zoomed
    if (m_live->zoom() > 1) record["zoom"] = m_live->zoom();
    m_c.setImagingRecord(std::move(record));
}

QString TrainerWindow::imagingHeader() const {
    const usim::SimulatorConfig& c = m_imaging;
    return QStringLiteral("%1 MHz · FR %2 Hz · D %3 cm · G %4 dB · DR %5 dB")
        .arg(c.sector.frequencyMhz)
        .arg(c.sector.frameRateHz(), 0, 'f', 0)
        .arg(c.sector.depthMm / 10.0, 0, 'f', 1)
        .arg(c.echo.gainDb)
        .arg(c.echo.dynamicRangeDb);
}

void TrainerWindow::refreshImagingSimulators() {
    const env::PatientContextPtr ctx = m_c.patient();
    // At the bank's own settings the patient's simulator and heart render (nothing to build).
    const bool own = m_imaging.toJson() == m_bank->simulatorConfig().toJson();
    m_imagingSim = ctx && !own ? ctx->simulator->withConfig(m_imaging) : nullptr;
    m_imagingHeart = m_heart && !own ? m_heart->withConfig(m_imaging) : nullptr;
}

void TrainerWindow::setMmode(bool on) {
    setCheckedQuietly(m_knobs.mmode, on);
    m_mmode->setVisible(on);
    m_mmode->clear();
    m_live->setMmodeCursor(on ? std::optional<double>(m_mmode->cursorDeg()) : std::nullopt);
    if (on) m_mmodeClock.start();
}

bool TrainerWindow::mmodeOn() const { return m_knobs.mmode->isChecked(); }

bool TrainerWindow::imagingKey(int key) {
    namespace k = usim::knobs;
    usim::SimulatorConfig c = m_imaging;
    switch (key) {
    case Qt::Key_PageDown: c.sector.depthMm = std::min(k::kMaxDepthMm, c.sector.depthMm + k::kDepthStepMm); break;
    case Qt::Key_PageUp: c.sector.depthMm = std::max(k::kMinDepthMm, c.sector.depthMm - k::kDepthStepMm); break;
    case Qt::Key_Up: c.echo.gainDb = std::min(k::kMaxGainDb, c.echo.gainDb + kGainStepDb); break;
    case Qt::Key_Down: c.echo.gainDb = std::max(k::kMinGainDb, c.echo.gainDb - kGainStepDb); break;
    case Qt::Key_Period: c.sector.sectorAngleDeg = std::min(k::kMaxSectorDeg, c.sector.sectorAngleDeg + k::kSectorStepDeg); break;
    case Qt::Key_Comma: c.sector.sectorAngleDeg = std::max(k::kMinSectorDeg, c.sector.sectorAngleDeg - k::kSectorStepDeg); break;
    case Qt::Key_BracketRight: c.echo.dynamicRangeDb = std::min(k::kMaxDynamicRangeDb, c.echo.dynamicRangeDb + kDynamicRangeStepDb); break;
    case Qt::Key_BracketLeft: c.echo.dynamicRangeDb = std::max(k::kMinDynamicRangeDb, c.echo.dynamicRangeDb - kDynamicRangeStepDb); break;
    case Qt::Key_K: m_knobs.calipers->toggle(); return true;
    case Qt::Key_L: m_knobs.trace->toggle(); return true;
    case Qt::Key_Plus:
    case Qt::Key_Equal: m_live->setZoom(m_live->zoom() * kZoomKeyStep); return true;
    case Qt::Key_Minus: m_live->setZoom(m_live->zoom() / kZoomKeyStep); return true;
    case Qt::Key_M: m_knobs.mmode->toggle(); return true;
    case Qt::Key_T: {  // the next transmit frequency, round
        const auto& f = k::kFrequenciesMhz;
        const auto it = std::find(f.begin(), f.end(), c.sector.frequencyMhz);
        c.sector.frequencyMhz = (it == f.end() || it + 1 == f.end()) ? f.front() : *(it + 1);
        break;
    }
    default: return false;
    }
    setImaging(c);
    return true;
}

} // namespace teesim::ui
