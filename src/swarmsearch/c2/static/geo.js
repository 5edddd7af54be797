// Lon/lat <-> local metres of a geographic instance (swarmsearch.geo's frame: an azimuthal
// equidistant projection centred on the launch point, x east, y north).
//
// The server uses PROJ's ellipsoidal aeqd; here a spherical aeqd is scaled by the WGS 84
// meridian (M) and prime-vertical (N) radii at the origin, which agrees with it to well
// under a metre over a few kilometres - plenty for drawing the area under the waypoints.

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

/** GeoJSON geometry (Polygon / MultiPolygon / Feature / FeatureCollection) -> list of polygons,
 * each a list of rings of [x, y] in local metres. */
export function geometryRings(geom, proj) {
  const out = [];
  const visit = (g) => {
    if (!g) return;
    if (g.type === "FeatureCollection") g.features.forEach((f) => visit(f));
    else if (g.type === "Feature") visit(g.geometry);
    else if (g.type === "GeometryCollection") g.geometries.forEach(visit);
    else if (g.type === "Polygon") out.push(g.coordinates.map((ring) => ring.map(([lo, la]) => proj.toXY(lo, la))));
    else if (g.type === "MultiPolygon") g.coordinates.forEach((p) => out.push(p.map((ring) => ring.map(([lo, la]) => proj.toXY(lo, la)))));
  };
  visit(geom);
  return out;
}

// Web Mercator tiles (slippy map numbering).
export function lonlatToTile(lon, lat, z) {
  const n = 2 ** z;
  const x = ((lon + 180) / 360) * n;
  const r = lat * RAD;
  const y = ((1 - Math.log(Math.tan(r) + 1 / Math.cos(r)) / Math.PI) / 2) * n;
  return [x, y];
}

export function tileToLonLat(x, y, z) {
  const n = 2 ** z;
  const lon = (x / n) * 360 - 180;
  const lat = Math.atan(Math.sinh(Math.PI * (1 - (2 * y) / n))) / RAD;
  return [lon, lat];
}
