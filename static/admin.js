// Experimenter pages: defaults on the study form, live progress on the dashboard.
(function () {
  "use strict";
  // page data: a JSON element (CSP allows no inline script)
  const dataEl = document.getElementById("dg-data");
  const DG = dataEl ? JSON.parse(dataEl.textContent) : {};

  // ---- new study form ----
  const form = document.getElementById("study-form");
  if (form) {
    const D = DG.defaults;
    const task = document.getElementById("task");
    const guidance = document.getElementById("guidance");
    function fillAlgos(keep) {
      const presets = D.conditions[guidance.value];
      for (let i = 0; i < D.rows; i++) {
        const sel = document.getElementById(`algo_${i}`);
        const want = keep ? sel.dataset.value : (presets[i] || presets[0]).algo;
        sel.innerHTML = "";
        for (const a of D.algos[guidance.value]) {
          const o = document.createElement("option");
          o.value = a; o.textContent = a; o.selected = a === want;
          sel.appendChild(o);
        }
      }
    }
    function fillParams(i) {
      const algo = document.getElementById(`algo_${i}`).value;
      document.getElementById(`params_${i}`).value = (D.params[task.value] || {})[algo] || "";
    }
    function applyDefaults() {
      const g = guidance.value, t = task.value, presets = D.conditions[g];
      fillAlgos(false);
      for (let i = 0; i < D.rows; i++) {
        const used = i < presets.length;
        document.getElementById(`label_${i}`).value = used ? presets[i].label : "";
        document.getElementById(`budget_${i}`).value = D.budgets[t][g];
        fillParams(i);
      }
      document.getElementById("instructions").value = D.instructions[t][g];
      document.getElementById("unit").textContent = D.units[g];
    }
    for (let i = 0; i < D.rows; i++) {
      document.getElementById(`algo_${i}`).addEventListener("change", () => fillParams(i));
    }
    task.addEventListener("change", applyDefaults);
    guidance.addEventListener("change", applyDefaults);
    document.getElementById("reset-defaults").addEventListener("click", applyDefaults);
    if (DG.keep) fillAlgos(true); else applyDefaults();
  }

  // ---- dashboard ----
  const table = document.getElementById("progress");
  if (!table) return;
  const study = DG.study;
  const esc = (s) => String(s).replace(/[&<>"]/g, (c) => ({"&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;"}[c]));

  function row(p) {
    const t = p.trial;
    const phase = `<span class="badge ${p.phase === "done" ? "done" : p.phase === "withdrawn" ? "withdrawn" : ""}">${esc(p.phase)}</span>`;
    const trial = t ? `${t.number}: ${esc(t.condition)}` : `<span class="muted">${p.trials_done} done</span>`;
    const prog = t ? `<span class="minibar"><div style="width:${t.budget ? Math.min(100, 100 * t.steps_done / t.budget) : 0}%"></div></span>${t.steps_done}/${t.budget}` : "";
    const queries = t ? `${t.queries_answered}/${t.queries_asked}` : "";
    const c = p.catch;
    const catchCell = c ? `${c.correct}/${c.answered}` + (c.accuracy === null ? "" : ` (${Math.round(100 * c.accuracy)}%)`) : "";
    const who = p.external_id ? `${p.number} <span class="muted small">${esc(p.external_id)}</span>` : `${p.number}`;
    const waiting = t && t.waiting_on !== "-" ? `<span class="badge ${esc(t.waiting_on)}">${esc(t.waiting_on)}</span>` : "";
    const canWithdraw = !["done", "withdrawn"].includes(p.phase);
    const action = canWithdraw ? `<button class="linklike withdraw" data-id="${p.id}">Withdraw</button>` : "";
    return `<tr data-id="${p.id}"><td>${who}</td><td>${esc(p.order.join(" → "))}</td><td class="phase">${phase}</td>` +
      `<td class="trial">${trial}</td><td class="steps">${prog}</td><td class="queries">${queries}</td><td class="catch">${catchCell}</td>` +
      `<td class="waiting">${waiting}</td><td><code class="link">${esc(p.link)}</code></td><td>${action}</td></tr>`;
  }

  async function refresh() {
    try {
      const res = await fetch(`/admin/api/studies/${study}/progress`, {cache: "no-store"});
      if (res.ok) {
        const data = await res.json();
        table.querySelector("tbody").innerHTML = data.participants.map(row).join("");
        const learners = data.learners || {running: 0, where: {}};
        const where = Object.entries(learners.where).map(([n, c]) => `${esc(n)}: ${c}`).join(", ");
        document.getElementById("summary").innerHTML = Object.entries(data.counts)
          .map(([k, v]) => `<span class="chip">${esc(k)}: <b>${v}</b></span>`).join("") +
          `<span class="chip" id="learners">learners running: <b>${learners.running}</b>` +
          `${where ? ` (${where})` : ""}</span>`;
      }
    } catch (e) { /* keep polling */ }
    setTimeout(refresh, 1000);
  }

  table.addEventListener("click", async (ev) => {
    const btn = ev.target.closest(".withdraw");
    if (!btn) return;
    if (!confirm("Withdraw this participant? Their robot stops and their link closes.")) return;
    await fetch(`/admin/api/participants/${btn.dataset.id}/withdraw`,
      {method: "POST", headers: {"X-CSRF-Token": DG.csrf}});
    refresh();
  });
  // The robot arm's STOP (real tasks): stops the arm within one step, until resumed.
  const stopBtn = document.getElementById("robot-stop");
  const resumeBtn = document.getElementById("robot-resume");
  if (stopBtn && resumeBtn) {
    stopBtn.addEventListener("click", async () => {
      await fetch("/admin/api/robot/stop", {method: "POST", headers: {"X-CSRF-Token": DG.csrf}});
      stopBtn.hidden = true; resumeBtn.hidden = false;
    });
    resumeBtn.addEventListener("click", async () => {
      await fetch("/admin/api/robot/resume", {method: "POST", headers: {"X-CSRF-Token": DG.csrf}});
      resumeBtn.hidden = true; stopBtn.hidden = false;
    });
  }
  refresh();
})();
