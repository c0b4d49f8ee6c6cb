// The trainer's measurements on the live image (docs/ARCHITECTURE.md §4): the distance calipers,
// the area trace, the zoom of a region, the M-mode cursor, and the biplane EF by the method of
// discs from LV traces stored at end-diastole and end-systole on ME 4CH and ME 2CH.
#include "ui/trainer_window.h"

#include "ui/mmode_strip.h"
#include "ui/sector_view.h"
#include "ui/trainer_window_internal.h"
#include "usim/measurements.h"

#include <QCheckBox>
#include <QFormLayout>
#include <QHBoxLayout>
#include <QLabel>
#include <QPushButton>
#include <QStatusBar>
#include <QtMath>

#include <cmath>

namespace teesim::ui {

using namespace trainer_detail;

namespace {
const char* const kEfSlotNames[TrainerWindow::kEfSlots] = {"4CH ED", "4CH ES", "2CH ED", "2CH ES"};

std::vector<usim::measure::PlanePoint> planePoints(const std::vector<QPointF>& points) {
    std::vector<usim::measure::PlanePoint> out;
    for (const QPointF& q : points) out.emplace_back(q.x(), q.y());
    return out;
}

usim::measure::DiscProfile discsOf(const std::vector<QPointF>& trace) {
    const auto outline = planePoints(trace);
    return usim::measure::discProfile(outline, usim::measure::tracedLongAxis(outline));
}
} // namespace

// The calipers', the trace's, the zoom's and the M-mode's controls, and what a click on the live
// image does with them.
void TrainerWindow::buildMeasurementControls(QFormLayout* form, QWidget* page) {
    ImagingControls& c = m_knobs;
    auto box = [&](const QString& text, const char* name) {
        auto* b = new QCheckBox(text, page);
        b->setObjectName(name);
        b->setFocusPolicy(Qt::NoFocus);
        form->addRow(b);
        return b;
    };
    c.zoomValue = new QLabel(QStringLiteral("×1.0 (+ / −, or the mouse wheel on the live image)"), page);
    form->addRow(QStringLiteral("Zoom"), c.zoomValue);
    connect(m_live, &SectorView::zoomChanged, this, [this](double z) {
        m_knobs.zoomValue->setText(QStringLiteral("×%1 (+ / −, or the mouse wheel on the live image)").arg(z, 0, 'f', 1));
        recordImaging();
        if (m_c.patient()) requestRender();  // the region at its own resolution
    });
    c.calipers = box(QStringLiteral("Calipers (K): click two points on the live image"), "imaging_calipers");
    c.trace = box(QStringLiteral("Trace (L): click or drag an outline; double-click ends it"), "imaging_trace");
    auto chooseTool = [this](SectorView::Tool tool) {
        setCheckedQuietly(m_knobs.calipers, tool == SectorView::Tool::Distance);
        setCheckedQuietly(m_knobs.trace, tool == SectorView::Tool::Trace);
        m_live->setTool(tool);
    };
    connect(c.calipers, &QCheckBox::toggled, this, [this, chooseTool](bool on) {
        chooseTool(on ? SectorView::Tool::Distance : SectorView::Tool::None);
        statusBar()->showMessage(on ? QStringLiteral("Calipers: click the first end on the live image") : QString(), 10000);
    });
    connect(c.trace, &QCheckBox::toggled, this, [this, chooseTool](bool on) {
        chooseTool(on ? SectorView::Tool::Trace : SectorView::Tool::None);
        statusBar()->showMessage(on ? QStringLiteral("Trace: click round the outline (a cavity from one annulus hinge to the other), "
                                                     "double-click to end")
                                    : QString(),
                                 kMessageMs);
    });
    connect(m_live, &SectorView::caliperChanged, this, [this] {
        const auto mm = m_live->caliperMm();
        if (mm) statusBar()->showMessage(QStringLiteral("Caliper: %1 mm").arg(*mm, 0, 'f', 1), kMessageMs);
        else if (!m_live->caliperEnds().empty()) statusBar()->showMessage(QStringLiteral("Calipers: click the second end"), 10000);
    });
    connect(m_live, &SectorView::traceChanged, this, [this] {
        if (const auto cm2 = m_live->traceAreaCm2()) statusBar()->showMessage(QStringLiteral("Area: %1 cm²").arg(*cm2, 0, 'f', 2), kMessageMs);
    });
    c.mmode = box(QStringLiteral("M-mode (M): the cursor through a click on the live image"), "imaging_mmode");
    connect(c.mmode, &QCheckBox::toggled, this, [this](bool on) { setMmode(on); });
    connect(m_live, &SectorView::pressedAt, this, [this](QPointF mm) {
        if (!mmodeOn() || mm.y() <= 0) return;
        m_mmode->setCursorDeg(qRadiansToDegrees(std::atan2(mm.x(), mm.y())));
        m_live->setMmodeCursor(m_mmode->cursorDeg());
    });
    buildEfControls(form, page);
    buildClipControls(form, page);
}

// Four buttons store the live trace in their slot; the label shows the volumes and the EF.
void TrainerWindow::buildEfControls(QFormLayout* form, QWidget* page) {
    auto* row = new QHBoxLayout();
    for (int i = 0; i < kEfSlots; ++i) {
        auto* b = new QPushButton(QString::fromLatin1(kEfSlotNames[i]), page);
        b->setObjectName(QStringLiteral("ef_store_%1").arg(i));
        b->setFocusPolicy(Qt::NoFocus);
        b->setToolTip(QStringLiteral("Store the finished trace of the LV as %1").arg(kEfSlotNames[i]));
        connect(b, &QPushButton::clicked, this, [this, i] {
            if (!storeEfTrace(EfSlot(i))) statusBar()->showMessage(QStringLiteral("EF: trace the LV first (L), then store it"), kMessageMs);
        });
        row->addWidget(b);
    }
    auto* clear = new QPushButton(QStringLiteral("Clear"), page);
    clear->setObjectName("ef_clear");
    clear->setFocusPolicy(Qt::NoFocus);
    connect(clear, &QPushButton::clicked, this, [this] { clearEfTraces(); });
    row->addWidget(clear);
    form->addRow(QStringLiteral("Biplane EF"), row);
    m_knobs.ef = new QLabel(page);
    m_knobs.ef->setObjectName("ef_result");
    m_knobs.ef->setWordWrap(true);
    form->addRow(m_knobs.ef);
    refreshEfLabel();
}

bool TrainerWindow::storeEfTrace(EfSlot slot) {
    if (!m_live->traceFinished()) return false;
    m_efTraces[size_t(slot)] = m_live->trace();
    refreshEfLabel();
    return true;
}

void TrainerWindow::clearEfTraces() {
    for (auto& t : m_efTraces) t.clear();
    refreshEfLabel();
}

std::optional<TrainerWindow::EfResult> TrainerWindow::efResult() const {
    auto stored = [this](EfSlot s) { return !m_efTraces[size_t(s)].empty(); };
    if (!stored(EfSlot::FourChamberEd) || !stored(EfSlot::FourChamberEs)) return std::nullopt;
    const bool biplane = stored(EfSlot::TwoChamberEd) && stored(EfSlot::TwoChamberEs);
    auto volume = [&](EfSlot fourChamber, EfSlot twoChamber) {
        const auto a = discsOf(m_efTraces[size_t(fourChamber)]);
        return biplane ? usim::measure::biplaneVolumeMl(a, discsOf(m_efTraces[size_t(twoChamber)])) : usim::measure::singlePlaneVolumeMl(a);
    };
    EfResult r;
    r.biplane = biplane;
    r.endDiastolicMl = volume(EfSlot::FourChamberEd, EfSlot::TwoChamberEd);
    r.endSystolicMl = volume(EfSlot::FourChamberEs, EfSlot::TwoChamberEs);
    if (!(r.endDiastolicMl > 0)) return std::nullopt;
    r.ejectionFractionPercent = usim::measure::ejectionFractionPercent(r.endDiastolicMl, r.endSystolicMl);
    return r;
}

void TrainerWindow::refreshEfLabel() {
    QStringList stored;
    for (int i = 0; i < kEfSlots; ++i)
        if (!m_efTraces[size_t(i)].empty()) stored << QString::fromLatin1(kEfSlotNames[i]);
    const std::optional<EfResult> r = efResult();
    QString text = r ? QStringLiteral("%1: EDV %2 ml · ESV %3 ml · EF %4 %")
                           .arg(r->biplane ? QStringLiteral("Biplane") : QStringLiteral("Single plane (4CH)"))
                           .arg(r->endDiastolicMl, 0, 'f', 0)
                           .arg(r->endSystolicMl, 0, 'f', 0)
                           .arg(r->ejectionFractionPercent, 0, 'f', 0)
                     : QStringLiteral("Trace the LV from hinge to hinge on ME 4CH and ME 2CH, frozen at end-diastole and at "
                                      "end-systole, and store each.");
    if (!stored.isEmpty()) text += QStringLiteral(" Stored: ") + stored.join(QStringLiteral(", ")) + QStringLiteral(".");
    m_knobs.ef->setText(text);
    if (r) statusBar()->showMessage(m_knobs.ef->text(), kMessageMs);
}

} // namespace teesim::ui
