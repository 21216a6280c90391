// The part of a map image worth showing: the bounding box of its interesting pixels.

/**
 * interestingRegion(image, isInteresting, margin) -> {x, y, width, height} in image pixels:
 * the box around every pixel for which isInteresting(r, g, b, corner) holds (corner: the
 * [r, g, b] of the top-left pixel, usually the background), grown by margin (a fraction of
 * its larger side), or the whole image when no pixel is.
 */
export function interestingRegion(image, isInteresting, margin = 0.06) {
  const width = image.naturalWidth;
  const height = image.naturalHeight;
  const scratch = document.createElement("canvas");
  Object.assign(scratch, { width, height });
  const context = scratch.getContext("2d", { willReadFrequently: true });
  context.drawImage(image, 0, 0);
  const pixels = context.getImageData(0, 0, width, height).data;
  const corner = [pixels[0], pixels[1], pixels[2]];
  let [x0, y0, x1, y1] = [width, height, -1, -1];
  for (let y = 0; y < height; y += 1) {
    for (let x = 0; x < width; x += 1) {
      const i = (y * width + x) * 4;
      if (isInteresting(pixels[i], pixels[i + 1], pixels[i + 2], corner)) {
        if (x < x0) x0 = x;
        if (x > x1) x1 = x;
        if (y < y0) y0 = y;
        if (y > y1) y1 = y;
      }
    }
  }
  if (x1 < 0) return { x: 0, y: 0, width, height };
  const pad = Math.ceil(margin * Math.max(x1 - x0, y1 - y0)) + 2;
  const x = Math.max(0, x0 - pad);
  const y = Math.max(0, y0 - pad);
  const right = Math.min(width, x1 + 1 + pad);
  const bottom = Math.min(height, y1 + 1 + pad);
  return { x, y, width: right - x, height: bottom - y };
}

/** Any pixel that differs from the top-left one (the unknown border of a map image). */
export function unlikeCorner(r, g, b, corner) {
  return Math.abs(r - corner[0]) + Math.abs(g - corner[1]) + Math.abs(b - corner[2]) > 6;
}

/** A canvas showing region of image, scaled up by whole pixels to about targetPx wide. */
export function croppedCanvas(image, region, targetPx = 640) {
  const scale = Math.max(1, Math.ceil(targetPx / Math.max(region.width, region.height)));
  const canvas = document.createElement("canvas");
  canvas.width = region.width * scale;
  canvas.height = region.height * scale;
  const context = canvas.getContext("2d");
  context.imageSmoothingEnabled = false;
  const { x, y, width, height } = region;
  context.drawImage(image, x, y, width, height, 0, 0, canvas.width, canvas.height);
  return canvas;
}
