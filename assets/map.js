// The map of a walk: Leaflet on tiles (WGS84) when the server has a tile URL and the walk a
// start point, else local metres on a plain grid (CRS.Simple: y = north, x = east, 1 unit =
// 1 m, so Leaflet's scale bar reads metres).
'use strict';

/** The drawn track keeps a point only this far from the last one kept [m] (and the last
 * point always): 5 cm is below a pixel at any zoom that shows a whole walk, and it bounds
 * the points drawn by the distance walked, not by the sample rate. */
const MIN_SPACING_M = 0.05;

/** Indices of `pts` ({north, east}) kept when thinned by distance. */
function thinByDistance(pts, spacing = MIN_SPACING_M) {
  if (pts.length === 0) return [];
  const keep = [0];
  const s2 = spacing * spacing;
  let last = pts[0];
  for (let i = 1; i < pts.length - 1; i++) {
    const p = pts[i], dn = p.north - last.north, de = p.east - last.east;
    if (dn * dn + de * de >= s2) { keep.push(i); last = p; }
  }
  if (pts.length > 1) keep.push(pts.length - 1);
  return keep;
}

/** A 1-2-5 step giving about `lines` grid lines over `span` metres. */
function niceStep(span, lines = 10) {
  const raw = Math.max(span, 1e-3) / lines;
  const p = Math.pow(10, Math.floor(Math.log10(raw)));
  for (const m of [1, 2, 5, 10]) if (m * p >= raw) return m * p;
  return 10 * p;
}

class WalkMap {
  /** mode: 'local' or 'tiles'. */
  constructor(container, mode, tilesUrl) {
    this.mode = mode;
    // One canvas for every vector layer: an hour's walk has thousands of footfalls, and a
    // path element each costs the browser far more than a circle drawn on a canvas.
    this.renderer = L.canvas({ padding: 0.5 });
    const opts = { renderer: this.renderer, zoomSnap: 0.25, preferCanvas: true };
    if (mode === 'local') Object.assign(opts, { crs: L.CRS.Simple, minZoom: -6, maxZoom: 10 });
    this.map = L.map(container, opts);
    container.dataset.mode = mode;
    L.control.scale({ imperial: false, maxWidth: 160 }).addTo(this.map);
    this.tileErrors = 0;
    if (mode === 'tiles') {
      this.tiles = L.tileLayer(tilesUrl, { maxZoom: 22, maxNativeZoom: 19 }).addTo(this.map);
      this.tiles.on('tileerror', () => {
        this.tileErrors++;
        container.dataset.tileErrors = this.tileErrors;
        if (this.onTileError) this.onTileError(this.tileErrors);
      });
    }
    this.grid = L.layerGroup().addTo(this.map);
    this.footfalls = L.layerGroup().addTo(this.map);
    this.track = null;
    this.marker = null;
  }

  /** Leaflet's coordinates of a point with north/east (and lat/lon on tiles). */
  at(p) {
    return this.mode === 'local' ? L.latLng(p.north, p.east) : L.latLng(p.lat, p.lon);
  }

  /** Draw the track (thinned by distance) and fit the view to it. */
  drawTrack(points) {
    const keep = thinByDistance(points);
    const latlngs = keep.map((i) => this.at(points[i]));
    if (this.track) this.track.remove();
    this.track = L.polyline(latlngs, {
      renderer: this.renderer, color: '#1d6fd1', weight: 3, className: 'track', interactive: false,
    }).addTo(this.map);
    if (latlngs.length) this.map.fitBounds(this.track.getBounds(), { padding: [20, 20] });
    if (this.mode === 'local') this.drawGrid(points);
    return latlngs.length;
  }

  /** Grid lines around the walk, every niceStep metres. */
  drawGrid(points) {
    this.grid.clearLayers();
    if (!points.length) return;
    let n0 = Infinity, n1 = -Infinity, e0 = Infinity, e1 = -Infinity;
    for (const p of points) {
      n0 = Math.min(n0, p.north); n1 = Math.max(n1, p.north);
      e0 = Math.min(e0, p.east); e1 = Math.max(e1, p.east);
    }
    const step = niceStep(Math.max(n1 - n0, e1 - e0));
    const pad = 5 * step;
    const lo = (x) => Math.floor((x - pad) / step) * step, hi = (x) => Math.ceil((x + pad) / step) * step;
    const [a, b, c, d] = [lo(n0), hi(n1), lo(e0), hi(e1)];
    const style = { renderer: this.renderer, weight: 1, className: 'grid-line', interactive: false };
    for (let n = a; n <= b + 1e-9; n += step) this.grid.addLayer(L.polyline([[n, c], [n, d]], style));
    for (let e = c; e <= d + 1e-9; e += step) this.grid.addLayer(L.polyline([[a, e], [b, e]], style));
    this.map.getContainer().dataset.gridStep = step;
  }

  /** One circle per footfall. */
  drawFootfalls(list) {
    this.footfalls.clearLayers();
    for (const f of list) {
      this.footfalls.addLayer(L.circleMarker(this.at(f), {
        renderer: this.renderer, radius: 3, color: '#e76f51', weight: 1, fillOpacity: 0.8,
        className: 'footfall', interactive: false,
      }));
    }
  }

  /** How many layers on the map have the class `name` (track, footfall, grid-line): what
   * the tests count, since a canvas has no element per layer. */
  count(name) {
    let n = 0;
    this.map.eachLayer((l) => { if (l.options && l.options.className === name) n++; });
    return n;
  }

  /** Put the walker's marker at `p`. */
  moveMarker(p) {
    if (!this.marker) {
      this.marker = L.circleMarker(this.at(p), {
        renderer: this.renderer, radius: 7, color: '#000', weight: 2, fillColor: '#ffd166',
        fillOpacity: 1, className: 'walker',
      }).addTo(this.map);
    } else {
      this.marker.setLatLng(this.at(p));
    }
  }
}

/** Position at walk time t on points sorted by t, linearly between neighbours. */
function positionAt(points, t) {
  let lo = 0, hi = points.length - 1;
  if (t <= points[0].t) return points[0];
  if (t >= points[hi].t) return points[hi];
  while (hi - lo > 1) {
    const mid = (lo + hi) >> 1;
    if (points[mid].t <= t) lo = mid; else hi = mid;
  }
  const a = points[lo], b = points[hi], w = (t - a.t) / (b.t - a.t);
  const mix = (k) => a[k] + w * (b[k] - a[k]);
  return { t, north: mix('north'), east: mix('east'), down: mix('down'), lat: mix('lat'), lon: mix('lon') };
}
