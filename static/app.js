// feedtta annotation page: keyboard shortcuts, the step scrubber, answers over the JSON API,
// and live refresh over Server-Sent Events. No inline script (the server's CSP forbids it).
"use strict";

// Who is labelling: asked once, kept in a cookie (a year), written into every event.
function annotatorField(say) {
  const who = document.getElementById("annotator");
  const cookie = document.cookie.split("; ").find((c) => c.startsWith("feedtta_annotator="));
  // Signed in with a key: the server names the person, and the box cannot be changed.
  if (who && who.readOnly) return function () { return who.value; };
  if (who && cookie) who.value = decodeURIComponent(cookie.slice("feedtta_annotator=".length));
  if (who) {
    who.addEventListener("change", () => {
      document.cookie = "feedtta_annotator=" + encodeURIComponent(who.value.trim()) +
        "; path=/; max-age=31536000; SameSite=Strict";
    });
    who.addEventListener("keydown", (e) => {
      if (e.key === "Enter") { who.blur(); e.preventDefault(); }
    });
  }
  // The name to send, or null after asking for it.
  return function () {
    const n = who ? who.value.trim() : "";
    if (n) return n;
    if (who) who.focus();
    say("who is labelling? type your name first (kept for the next pages)", true);
    return null;
  };
}

(function () {
  const root = document.getElementById("annotate");
  if (!root) return;
  const name = root.dataset.session;
  const episode = root.dataset.episode;
  const seq = Number(root.dataset.seq);
  const lastStep = Number(root.dataset.lastStep);
  const revealed = root.dataset.revealed === "1";
  const shown = root.dataset.shown === "1";
  const finished = root.dataset.finished === "1";
  // An earlier answer on the page (judged again, watched again): the buttons change it.
  const target = root.dataset.target ? Number(root.dataset.target) : null;
  const panoSeq = Number(root.dataset.panoSeq || seq);
  const keep = root.dataset.keep || "";
  // One id per tab: a retried request (lost response) is recognised, another tab is not.
  let client = sessionStorage.getItem("feedtta-client");
  if (!client) {
    client = Math.random().toString(36).slice(2) + Date.now().toString(36);
    sessionStorage.setItem("feedtta-client", client);
  }
  const msg = document.getElementById("msg");
  let busy = false;

  function say(text, bad) {
    if (!msg) return;
    msg.textContent = text;
    msg.className = bad ? "error" : "";
  }

  const annotator = annotatorField(say);
  const notice = sessionStorage.getItem("feedtta-notice");
  if (notice) {
    sessionStorage.removeItem("feedtta-notice");
    say(notice, true);
  }

  function reload() {
    window.location.assign("/s/" + encodeURIComponent(name));
  }

  async function post(path, body) {
    if (busy) return;
    busy = true;
    say("saving…");
    for (let attempt = 0; attempt < 3; attempt++) {
      let response;
      try {
        response = await fetch("/api/sessions/" + encodeURIComponent(name) + "/" + path, {
          method: "POST",
          headers: { "Content-Type": "application/json" },
          credentials: "same-origin",
          body: JSON.stringify(body),
        });
      } catch (e) {
        // The answer may have been applied with the reply lost: the same request again is safe.
        say("connection lost, retrying…", true);
        await new Promise((r) => setTimeout(r, 500 * (attempt + 1)));
        continue;
      }
      if (response.ok) {
        reload();
        return;
      }
      // Signed out meanwhile (the sign-in lapsed, the key was revoked): the page, loaded
      // again, is the sign-in page saying which.
      if (response.status === 401) {
        window.location.reload();
        return;
      }
      let detail = "";
      let recovered = false;
      try {
        const body = await response.json();
        detail = body.error || "";
        recovered = body.recovered === true;
      } catch (e) {
        detail = response.statusText;
      }
      if (recovered) {
        // The learner failed and the session was reopened from its log: the page reloads
        // the session as it now is and keeps saying what happened.
        sessionStorage.setItem("feedtta-notice", detail);
        reload();
      } else if (response.status === 409) {
        say("someone else answered first: " + detail + " — refreshing", true);
        setTimeout(reload, 900);
      } else {
        say(detail || "error " + response.status, true);
        busy = false;
      }
      return;
    }
    say("the server is unreachable; nothing was lost, try again", true);
    busy = false;
  }

  // The comment box's text goes with whichever answer is given (none when empty).
  function withComment(body) {
    const box = document.getElementById("comment");
    const text = box ? box.value.trim() : "";
    if (text) body.comment = text;
    return body;
  }
  // The answer on the page is an earlier one (judged again, watched again): change it.
  function relabelTarget(feedback, a) {
    post("relabel", { seq: seq, target: target, feedback: feedback, client: client, annotator: a });
  }
  function answer(feedback) {
    if (finished) return;
    const a = annotator();
    if (a === null) return;
    if (target !== null) return relabelTarget(feedback, a);
    post("feedback", withComment({ episode_id: episode, seq: seq, feedback: feedback, client: client, revealed_goal: revealed, annotator: a }));
  }
  function skip() {
    if (finished) return;
    const a = annotator();
    if (a === null) return;
    if (target !== null) return relabelTarget("skip", a);
    post("skip", withComment({ episode_id: episode, seq: seq, client: client, annotator: a }));
  }
  function unsure() {
    if (finished) return;
    const a = annotator();
    if (a === null) return;
    // On an earlier answer (judged again, watched again) unsure changes it to a skip.
    if (target !== null) return relabelTarget("skip", a);
    const reason = document.getElementById("reason");
    const body = { episode_id: episode, seq: seq, feedback: "unsure", client: client, annotator: a };
    if (reason) body.reason = reason.value;
    post("feedback", withComment(body));
  }
  function undo() {
    const a = annotator();
    if (a === null) return;
    post("undo", { seq: seq, client: client, annotator: a });
  }

  // The step scrubber: the panorama, the map marker and the step's policy line follow.
  const pano = document.getElementById("pano");
  const scrub = document.getElementById("scrub");
  const label = document.getElementById("step-label");
  let step = 0;
  let timer = null;
  function show(t) {
    step = Math.max(0, Math.min(lastStep, t));
    if (scrub) scrub.value = String(step);
    if (label) label.textContent = "step " + (step + 1) + " / " + (lastStep + 1);
    if (pano) pano.src = "/s/" + encodeURIComponent(name) + "/pano/" + panoSeq + "/" + step;
    document.querySelectorAll("[data-step]").forEach((el) => {
      el.classList.toggle("current", Number(el.dataset.step) === step);
    });
    // The instruction's words naming something in view at this step.
    document.querySelectorAll("[data-in-view]").forEach((el) => {
      el.classList.toggle("inview", el.dataset.inView.split(" ").includes(String(step)));
    });
  }
  function play() {
    if (timer) {
      clearInterval(timer);
      timer = null;
      return;
    }
    if (step >= lastStep) show(0);
    timer = setInterval(() => {
      if (step >= lastStep) {
        clearInterval(timer);
        timer = null;
      } else show(step + 1);
    }, 700);
  }
  if (scrub) scrub.addEventListener("input", () => show(Number(scrub.value)));
  const on = (id, f) => {
    const el = document.getElementById(id);
    if (el) el.addEventListener("click", f);
  };
  on("prev", () => show(step - 1));
  on("next", () => show(step + 1));
  on("play", play);
  on("success", () => answer("success"));
  on("fail", () => answer("fail"));
  on("skip", skip);
  on("unsure", unsure);
  on("undo", undo);
  // Opens where the agent stopped, as the terminal does: that is what is judged.
  if (!finished) show(lastStep);

  document.addEventListener("keydown", (e) => {
    if (e.ctrlKey || e.metaKey || e.altKey) return;
    if (e.target instanceof HTMLInputElement && e.target.type !== "range") return;
    switch (e.key) {
      case "s": case "y": answer("success"); break;
      case "f": case "n": answer("fail"); break;
      case "k": skip(); break;
      case "x": unsure(); break;
      case "u": undo(); break;
      case "g":
        if (!finished) window.location.assign("/s/" + encodeURIComponent(name) + "?" + keep + (shown ? "reveal=2" : "reveal=1"));
        break;
      case "p": {
        const guess = document.getElementById("guess");
        if (guess) guess.open = !guess.open;
        break;
      }
      case "Home": show(0); break;
      case "End": show(lastStep); break;
      case "ArrowLeft": case "h": show(step - 1); break;
      case "ArrowRight": case "l": show(step + 1); break;
      case " ": play(); break;
      default: return;
    }
    e.preventDefault();
  });

  // Another tab (or person) answered, or undid: this page is stale.
  const source = new EventSource("/s/" + encodeURIComponent(name) + "/events");
  source.addEventListener("update", (e) => {
    try {
      const data = JSON.parse(e.data);
      if (root.dataset.busy === "1" && data.predictor_busy) {
        // The predictor at work: its progress, without reloading the page each slice.
        const p = document.getElementById("progress");
        if (p) p.textContent = data.answered + " / " + data.episodes + " answered";
        const bar = document.querySelector(".progress progress");
        if (bar) bar.value = data.answered;
        return;
      }
      if (data.next_seq !== seq && !busy) {
        say("updated elsewhere — refreshing");
        reload();
      }
    } catch (err) {
      /* a malformed event is ignored */
    }
  });
})();

// The history page: change an earlier answer (one logged event; the learner is rebuilt).
(function () {
  const root = document.getElementById("history");
  if (!root) return;
  const name = root.dataset.session;
  const seq = Number(root.dataset.seq);
  const msg = document.getElementById("msg");
  function say(text, bad) {
    if (!msg) return;
    msg.textContent = text;
    msg.className = bad ? "error" : "";
  }
  const annotator = annotatorField(say);
  let busy = false;
  document.querySelectorAll("button.relabel").forEach((b) => {
    b.addEventListener("click", async () => {
      if (busy) return;
      const a = annotator();
      if (a === null) return;
      busy = true;
      say("rebuilding the learner from that answer…");
      let response;
      try {
        response = await fetch("/api/sessions/" + encodeURIComponent(name) + "/relabel", {
          method: "POST",
          headers: { "Content-Type": "application/json" },
          credentials: "same-origin",
          body: JSON.stringify({ seq: seq, target: Number(b.dataset.target), feedback: b.dataset.feedback, annotator: a }),
        });
      } catch (e) {
        say("the server is unreachable; nothing changed, try again", true);
        busy = false;
        return;
      }
      if (response.ok) {
        window.location.reload();
        return;
      }
      let detail = response.statusText;
      try { detail = (await response.json()).error || detail; } catch (e) { /* not JSON */ }
      say(detail + (response.status === 409 ? " — refreshing" : ""), true);
      if (response.status === 409) setTimeout(() => window.location.reload(), 900);
      busy = false;
    });
  });
})();
