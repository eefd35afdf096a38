// The participant's page: the server decides the phase; this script only shows it,
// sends keys / clicks, and reloads when the server says the phase changed.
(function () {
  "use strict";
  // page data: a JSON element (CSP allows no inline script), read once
  const DG = JSON.parse(document.getElementById("dg-data").textContent);
  const token = DG.token;
  const api = (path) => `/p/${token}/api/${path}`;

  async function post(path, body) {
    const res = await fetch(api(path), {
      method: "POST",
      headers: {"Content-Type": "application/json"},
      body: JSON.stringify(body || {}),
    });
    const data = await res.json().catch(() => ({}));
    if (!res.ok) throw new Error(data.detail || `request failed (${res.status})`);
    return data;
  }

  const startBtn = document.getElementById("start");
  if (startBtn) startBtn.addEventListener("click", async () => {
    startBtn.disabled = true;
    try { await post("start"); } catch (e) { /* already started: the reload shows where */ }
    location.reload();
  });

  const nextBtn = document.getElementById("next");
  if (nextBtn) nextBtn.addEventListener("click", async () => {
    nextBtn.disabled = true;
    try { await post("next"); } catch (e) { /* the reload shows where we are */ }
    location.reload();
  });

  const form = document.getElementById("survey-form");
  if (form) form.addEventListener("submit", async (ev) => {
    ev.preventDefault();
    const ratings = [];
    const missing = [];
    for (const code of DG.codes) {
      for (let t = 1; t <= DG.nTrials; t++) {
        const checked = form.querySelector(`input[name="${code}_${t}"]:checked`);
        if (checked) ratings.push({trial: t, question: code, value: Number(checked.value)});
        else missing.push(`${code}${t}`);
      }
    }
    const err = document.getElementById("survey-error");
    if (missing.length) {
      err.textContent = "Please answer every question for every trial.";
      err.hidden = false;
      return;
    }
    try {
      await post("survey", {ratings, comment: document.getElementById("comment").value});
      location.reload();
    } catch (e) {
      err.textContent = e.message;
      err.hidden = false;
    }
  });

  const trialEl = document.getElementById("trial");
  if (!trialEl) return;

  const keys = DG.keys;
  // What the guidance type says about its page (app/guidance: page_data): the clips a
  // query shows (its partial's videos clip-a, clip-b, ... in that order), its keys, and
  // whether the robot's latest motion shows between queries
  const clipCount = Math.max(1, Number(DG.clips) || 1);
  const videos = Array.from({length: clipCount}, (_, i) =>
    document.getElementById(`clip-${String.fromCharCode(97 + i)}`)).filter(Boolean);
  const stage = document.getElementById("stage");
  const statusEl = document.getElementById("status");
  const statusText = document.getElementById("status-text");
  const buttons = Array.from(document.querySelectorAll(".answer"));
  const captionA = document.getElementById("caption-a");
  const showsMotion = Boolean(DG.shows_motion);
  let pending = null;   // the query on screen
  let sending = false;

  function setClip(video, url) {
    if (!url) return;
    if (video.dataset.src !== url) {
      video.dataset.src = url;
      video.src = url;
      video.play().catch(() => {});
    }
    stage.classList.add("has-clip");
  }

  // A clip that failed to load (the server restarting, a dropped connection) is asked for
  // again every half second while it is still the one to show: its query's state does
  // not change when the server is back, so nothing else would load it again.
  videos.forEach((video) => {
    video.addEventListener("error", () => {
      const url = video.dataset.src;
      setTimeout(() => {
        if (!url || video.dataset.src !== url) return;
        video.src = url;
        video.play().catch(() => {});
      }, 500);
    });
  });

  // Two clips to compare start together, from their first frame, once both can play
  // (a person compares them side by side; the first one loaded would otherwise run ahead).
  let together = 0;  // which pair is loading (a pair replaced before it played is ignored)
  function showTogether(urls) {
    const shown = urls.map((url, i) => videos[i]).filter(Boolean);
    if (shown.every((v, i) => v.dataset.src === urls[i])) return;
    const pair = ++together;
    let ready = 0;
    shown.forEach((video, i) => {
      video.autoplay = false;
      video.pause();
      video.addEventListener("canplay", () => {
        if (pair !== together) return;
        ready += 1;
        if (ready === shown.length) {
          // (from their first frame; setting currentTime seeks even to where a clip is,
          // so only a clip that ran ahead is put back)
          shown.forEach((v) => {
            if (v.currentTime !== 0) v.currentTime = 0;
            v.play().catch(() => {});
          });
        }
      }, {once: true});
      video.dataset.src = urls[i];
      video.src = urls[i];
    });
    setTimeout(() => {  // one clip will not load: play what there is
      if (pair === together && ready < shown.length) shown.forEach((v) => v.play().catch(() => {}));
    }, 3000);
    stage.classList.add("has-clip");
  }

  const TEXT = {
    robot: "The robot is practising…",
    person: DG.ask,
    queue: "Waiting for a free robot, it will start shortly…",
    arm: "Waiting for the robot: another participant is using it, your trial starts when it is free…",
    nobody: "Trial finished.",
    idle: "Paused: the robot waited a long time for your answer. Press any key to go on: you will see the same question again.",
  };
  const resumeBtn = document.getElementById("resume");
  let idle = false;  // the trial went idle (its query unanswered too long): a key resumes it

  function render(state) {
    if (state.phase !== "trial") { location.reload(); return; }
    const t = state.trial;
    const pct = t.budget ? Math.min(100, 100 * t.steps_done / t.budget) : 0;
    document.getElementById("bar").style.width = `${pct}%`;
    document.getElementById("progress-text").textContent = `${t.steps_done} / ${t.budget} ${t.unit}`;
    document.getElementById("counts").textContent =
      `${t.queries_answered} of ${t.queries_asked} questions answered`;
    statusEl.dataset.waiting = t.waiting_on;
    statusText.textContent = TEXT[t.waiting_on] || "";
    idle = t.waiting_on === "idle";
    if (resumeBtn) resumeBtn.hidden = !idle;
    const q = state.query;
    pending = q;
    stage.dataset.query = q ? String(q.id) : "";
    stage.classList.toggle("asking", Boolean(q));
    if (q) {
      if (videos.length > 1) showTogether(q.clips.slice(0, videos.length));
      else setClip(videos[0], q.clips[0]);
      if (captionA && showsMotion) captionA.textContent = `Question ${q.seq + 1}: what the robot just did`;
    } else if (t.latest_clip && showsMotion) {
      setClip(videos[0], t.latest_clip);
      if (captionA) captionA.textContent = "Latest motion";
    }
    buttons.forEach((b) => { b.disabled = !q || sending; });
  }

  // The state answer's ETag: a poll sends it back and gets 304 (no body, nothing to
  // re-draw) while nothing changed. An answer's follow-up read asks unconditionally.
  let etag = null;
  async function readState(conditional) {
    const headers = conditional && etag ? {"If-None-Match": etag} : {};
    const res = await fetch(api("state"), {cache: "no-store", headers});
    if (res.status === 304 || !res.ok) return;
    etag = res.headers.get("ETag");
    render(await res.json());
  }

  // Push: the server sends the state as it changes (server-sent events, /api/events).
  // While the stream is open the page polls only every 5 s as a safety net; when it drops,
  // the browser reconnects by itself and the page polls at the old pace meanwhile.
  let stream = null;
  const pushing = () => stream !== null && stream.readyState === 1;
  function listen() {
    if (!window.EventSource) return;
    stream = new EventSource(api("events"));
    stream.addEventListener("state", (ev) => {
      try { render(JSON.parse(ev.data)); } catch (e) { /* the next event or poll shows it */ }
    });
  }

  async function poll() {
    try {
      await readState(true);
    } catch (e) { /* the server may be restarting: keep polling */ }
    setTimeout(poll, pushing() ? 5000 : (pending ? 700 : 350));
  }

  async function send(key) {
    if (!pending || sending) return;
    const q = pending;
    sending = true;
    buttons.forEach((b) => { b.disabled = true; b.classList.toggle("pressed", b.dataset.key === key); });
    try {
      await post("answer", {query_id: q.id, key});
    } catch (e) { /* already answered or closed: the next state shows the truth */ }
    // (a pushed state may already show the next query: keep it answerable)
    if (pending && pending.id === q.id) pending = null;
    sending = false;
    buttons.forEach((b) => { b.disabled = !pending; });
    setTimeout(() => buttons.forEach((b) => b.classList.remove("pressed")), 200);
    if (pushing()) return;  // the stream brings the next query the moment it is stored
    await readState(false);
    // Without the stream: the next query often follows within ~0.1 s (a preference worker
    // prepares it while the person watches): look again every 0.1 s for 1.5 s rather than
    // wait for the poll loop's next read (up to 0.7 s away). 304 until it changes.
    for (let i = 0; i < 15 && !pending && !sending && !pushing(); i++) {
      await new Promise((resolve) => setTimeout(resolve, 100));
      try { await readState(true); } catch (e) { break; }
    }
  }

  let resuming = false;
  async function resume() {
    if (!idle || resuming) return;
    resuming = true;
    try {
      render(await post("resume"));
    } catch (e) { /* the next state shows the truth */ }
    resuming = false;
  }

  document.addEventListener("keydown", (ev) => {
    if (ev.repeat || ev.ctrlKey || ev.metaKey || ev.altKey) return;
    if (idle) { ev.preventDefault(); resume(); return; }
    const key = ev.key.toUpperCase();
    if (keys.includes(key)) { ev.preventDefault(); send(key); }
  });
  buttons.forEach((b) => b.addEventListener("click", () => send(b.dataset.key)));
  if (resumeBtn) resumeBtn.addEventListener("click", resume);
  listen();
  poll();
})();
