// The live page: follow a walk as its device streams it, over the watch WebSocket opened
// with a one-use ticket (a browser cannot send the key as a header on a WebSocket).
'use strict';

/** Wait before reconnecting after a drop [ms], doubled each failure up to the cap. */
const RECONNECT_MS = 500;
const RECONNECT_MAX_MS = 8000;

pages.live = async function (root, id) {
  const s = await api.json(`/v1/sessions/${encodeURIComponent(id)}`);
  const state = el('div', { class: 'live-state card' },
    el('span', {}, 'Connection: ', el('b', { id: 'conn' }, 'connecting')),
    el('span', {}, 'Steps: ', el('b', { id: 'steps' }, '0')),
    el('span', {}, 'Now: ', el('b', { id: 'moving' }, '—')),
    el('span', {}, 'Walk time: ', el('b', { id: 'live-t' }, '—')),
    el('span', {}, 'Positions: ', el('b', { id: 'positions' }, '0')));
  const mapDiv = el('div', { id: 'map' });
  root.append(el('h1', {}, 'Live: ', s.name || s.id), state, el('div', { class: 'card' }, mapDiv),
    el('p', {}, el('a', { href: `#/session/${s.id}`, id: 'session-link' }, 'Session page')));
  const config = await loadWebConfig();
  const mode = config.tiles_url && s.start.given ? 'tiles' : 'local';
  const wm = new WalkMap(mapDiv, mode, config.tiles_url);
  wm.map.setView(mode === 'local' ? [0, 0] : [s.start.latitude_deg, s.start.longitude_deg], mode === 'local' ? 3 : 19);
  const trail = L.polyline([], { color: '#1d6fd1', weight: 3, className: 'track' }).addTo(wm.map);
  let positions = [];
  let ended = false, socket = null, timer = null, wait = RECONNECT_MS, fitted = false;
  const $ = (q) => root.querySelector(q);
  window.pednavLive = { trail, get positions() { return positions.length; }, get ended() { return ended; } };
  onLeave(() => { ended = true; clearTimeout(timer); if (socket) socket.close(); wm.map.remove(); });

  const onPosition = (p) => {
    // After a reconnect the server sends the positions so far again: keep the trail once.
    if (positions.length && p.t <= positions[positions.length - 1].t) return;
    positions.push(p);
    trail.addLatLng(wm.at(p));
    wm.moveMarker(p);
    $('#steps').textContent = p.steps;
    $('#moving').textContent = p.stationary ? 'stationary' : 'moving';
    $('#live-t').textContent = `${p.t.toFixed(1)} s`;
    $('#positions').textContent = positions.length;
    root.dataset.positions = positions.length;
    if (!fitted && positions.length > 20) {
      fitted = true;
      wm.map.fitBounds(trail.getBounds(), { padding: [40, 40] });
      if (mode === 'local') wm.drawGrid(positions);
    }
    else if (!wm.map.getBounds().contains(wm.at(p))) wm.map.panTo(wm.at(p));
  };

  const connect = async () => {
    if (ended) return;
    $('#conn').textContent = 'connecting';
    let ticket;
    try {
      ticket = await api.json(`/v1/sessions/${s.id}/live/ticket`, { method: 'POST' });
    } catch (e) {
      $('#conn').textContent = `cannot connect: ${e.message}`;
      return retry();
    }
    const url = new URL(ticket.url, location.href);
    url.protocol = url.protocol === 'https:' ? 'wss:' : 'ws:';
    socket = new WebSocket(url, 'pednav.v1');
    socket.onopen = () => { $('#conn').textContent = 'connected'; wait = RECONNECT_MS; };
    socket.onmessage = (ev) => {
      const m = JSON.parse(ev.data);
      if (m.type === 'position') onPosition(m);
      else if (m.type === 'ended') {
        ended = true;
        $('#conn').textContent = 'the walk has ended';
        root.dataset.ended = 'true';
        // The whole walk in view, and in local metres the grid under all of it (the one
        // drawn at the start covers its first metres).
        if (positions.length) {
          wm.map.fitBounds(trail.getBounds(), { padding: [40, 40] });
          if (mode === 'local') wm.drawGrid(positions);
        }
      }
    };
    socket.onclose = (ev) => {
      if (ended) return;
      $('#conn').textContent = `dropped (${ev.code || 'no code'}${ev.reason ? ': ' + ev.reason : ''}); reconnecting`;
      retry();
    };
  };
  const retry = () => {
    clearTimeout(timer);
    timer = setTimeout(connect, wait);
    wait = Math.min(2 * wait, RECONNECT_MAX_MS);
  };
  connect();
};
