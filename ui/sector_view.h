#pragma once
// Shows a TEE sector image the way TEE machines do: the image, a depth scale in centimetres
// along the sector's edge and the omniplane angle as a dial with its value.

#include <QImage>
#include <QWidget>

namespace teesim::ui {

class SectorView : public QWidget {
    Q_OBJECT
public:
    explicit SectorView(const QString& title, QWidget* parent = nullptr);
    // The image, its scale (mm per image pixel, depth of the sector, the apex's row) and the
    // omniplane angle.
    void setImage(const QImage& image, double mmPerPixel, double depthMm, double omniplaneDeg, double apexYPx = 0);
    void setMessage(const QString& message);
    // The machine's settings as its image header shows them (right of the title).
    void setHeader(const QString& header);
    const QString& header() const { return m_header; }
    // An image without a scale (a goal image from a file): drawn whole, keeping its aspect,
    // without depth scale or omniplane dial, with `caption` across its foot.
    void setPlainImage(const QImage& image, const QString& caption);
    bool plain() const { return m_plain; }
    const QImage& image() const { return m_image; }
    double depthMm() const { return m_depthMm; }        // the shown image's scale
    double mmPerPixel() const { return m_mmPerPixel; }
    // Where the sector is drawn (widget pixels): the image cropped to the sector's depth,
    // scaled to the free area keeping its aspect, centred; empty without an image.
    QRect imageRect() const;
    // The square render size that shows the sector at about one image pixel per screen pixel.
    int renderSide(int minSide, int maxSide) const;
    QSize sizeHint() const override { return {420, 340}; }

protected:
    void paintEvent(QPaintEvent*) override;

private:
    QRect imageArea() const;
    QRect sourceRect() const;  // the image's rows that hold the sector (apex margin + depth)
    QString m_title, m_message, m_caption, m_header;
    bool m_plain = false;
    QImage m_image;
    double m_mmPerPixel = 1, m_depthMm = 140, m_omniplaneDeg = 0, m_apexYPx = 0;
};

} // namespace teesim::ui
