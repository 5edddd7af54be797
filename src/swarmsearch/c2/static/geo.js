// Lon/lat <-> local metres of a geographic instance (swarmsearch.geo's frame: an azimuthal
// equidistant projection centred on the launch point, x east, y north).
//
// The server uses PROJ's ellipsoidal aeqd; here a spherical aeqd is scaled by the WGS 84
// meridian (M) and prime-vertical (N) radii at the origin, which agrees with it to well
// under a metre over a few kilometres - plenty for drawing the waypoints on the map (the
// area, zones and UAV positions are drawn from the server's lon/lat).

const A = 6378137.0;
const F = 1 / 298.257223563;
const E2 = F * (2 - F);
const RAD = Math.PI / 180;

export function makeFrame(frame) {
  if (!frame || !frame.origin) return null;
  const lat0 = frame.origin.lat * RAD;
  const lon0 = frame.origin.lon * RAD;
  const s = Math.sin(lat0);
  const w = Math.sqrt(1 - E2 * s * s);
  const N = A / w; // prime vertical radius
  const M = (A * (1 - E2)) / (w * w * w); // meridian radius
  const sin0 = Math.sin(lat0);
  const cos0 = Math.cos(lat0);

  function toXY(lon, lat) {
    const phi = lat * RAD;
    const dl = lon * RAD - lon0;
    const cosc = Math.min(1, Math.max(-1, sin0 * Math.sin(phi) + cos0 * Math.cos(phi) * Math.cos(dl)));
    const c = Math.acos(cosc);
    const k = c < 1e-12 ? 1 : c / Math.sin(c);
    const u = k * Math.cos(phi) * Math.sin(dl);
    const v = k * (cos0 * Math.sin(phi) - sin0 * Math.cos(phi) * Math.cos(dl));
    return [u * N, v * M];
  }

  function toLonLat(x, y) {
    const u = x / N;
    const v = y / M;
    const c = Math.hypot(u, v);
    if (c < 1e-15) return [lon0 / RAD, lat0 / RAD];
    const sc = Math.sin(c);
    const cc = Math.cos(c);
    const phi = Math.asin(cc * sin0 + (v * sc * cos0) / c);
    const lam = lon0 + Math.atan2(u * sc, c * cos0 * cc - v * sin0 * sc);
    return [lam / RAD, phi / RAD];
  }

  return { toXY, toLonLat, lat0: frame.origin.lat, lon0: frame.origin.lon };
}
