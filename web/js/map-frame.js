// Map preview pixels <-> world metres. Row 0 is the top of the map (the largest y).
//
// Pixel (c, r) of an image with one pixel per cell has its centre at
//   x = origin_x + (c + 0.5) * res,   y = origin_y + (rows - r - 0.5) * res.
// Here (u, v) are continuous image coordinates (pixel c spans u in [c, c + 1)), and a
// downscaled preview has metresPerPixel > res (the X-Pixel-Metres header).

/** The frame of a preview image of world (an entry of GET /api/worlds). */
export function previewFrame(world, imageWidth, imageHeight, metresPerPixelHeader) {
  const metresPerPixel =
    Number.parseFloat(metresPerPixelHeader) || (world.cols * world.resolution_m) / imageWidth;
  return {
    originX: world.origin[0],
    topY: world.origin[1] + world.rows * world.resolution_m,
    metresPerPixel,
    width: imageWidth,
    height: imageHeight,
  };
}

export function worldFromPixel(frame, u, v) {
  return [frame.originX + u * frame.metresPerPixel, frame.topY - v * frame.metresPerPixel];
}

export function pixelFromWorld(frame, x, y) {
  return [(x - frame.originX) / frame.metresPerPixel, (frame.topY - y) / frame.metresPerPixel];
}
