// The trial page: play the clip, unlock the answers after it ended once, save the answer.
// Every POST is retried until the server answers; the page moves on only after a 200.
"use strict";
(function () {
  const root = document.getElementById("trial");
  const video = document.getElementById("clip");
  const playButton = document.getElementById("play");
  const form = document.getElementById("answer");
  const status = document.getElementById("status");
  const warning = document.getElementById("warning");
  const csrf = document.querySelector('meta[name="csrf-token"]').content;
  const clipId = root.dataset.clipId;
  let furthest = 0;  // seconds watched so far; seeking beyond it is undone
  let unlocked = false;
  let confirmSame = false;
  let events = Promise.resolve();

  const sleep = (ms) => new Promise((resolve) => setTimeout(resolve, ms));

  async function post(url, body) {
    for (let attempt = 0; ; attempt++) {
      try {
        const response = await fetch(url, {
          method: "POST",
          headers: {"Content-Type": "application/json", "X-CSRFToken": csrf},
          body: JSON.stringify(body),
          credentials: "same-origin",
        });
        if (response.status < 500) {
          return {status: response.status, data: await response.json()};
        }
      } catch (err) {
        // network failure: retry below
      }
      status.textContent = "saving… (retrying)";
      await sleep(Math.min(500 * 2 ** attempt, 5000));
    }
  }

  function sendEvent(kind) {
    const body = {clip_id: clipId, kind: kind, media_time_s: video.currentTime};
    events = events.then(() => post(root.dataset.eventUrl, body));
    return events;
  }

  function setEnabled(enabled) {
    form.querySelectorAll("input, textarea, button").forEach((el) => { el.disabled = !enabled; });
  }

  playButton.addEventListener("click", () => {
    video.play();
  });
  video.addEventListener("play", () => {
    playButton.disabled = true;
    sendEvent("play");
  });
  video.addEventListener("pause", () => {
    if (video.ended) return;
    playButton.disabled = false;  // paused by the browser or a background tab: let the participant resume
    sendEvent("pause");
  });
  video.addEventListener("timeupdate", () => {
    if (!video.seeking) furthest = Math.max(furthest, video.currentTime);
  });
  video.addEventListener("seeking", () => {
    if (video.currentTime > furthest + 0.25) {
      video.currentTime = furthest;
      sendEvent("seek-blocked");
    }
  });
  video.addEventListener("ended", async () => {
    playButton.textContent = "Replay";
    playButton.disabled = false;
    furthest = video.duration;
    if (unlocked) return;
    const result = await sendEvent("ended");
    if (result.status === 200) {
      unlocked = true;
      setEnabled(true);
      document.getElementById("watch-hint").hidden = true;
    } else {
      status.textContent = result.data.error;
    }
  });

  form.addEventListener("change", () => {
    confirmSame = false;
    warning.hidden = true;
    document.getElementById("submit").textContent = "Next";
  });

  form.addEventListener("submit", async (submitEvent) => {
    submitEvent.preventDefault();
    const data = new FormData(form);
    const body = {
      clip_id: clipId,
      idempotency_key: root.dataset.key,
      most_natural: data.get("most_natural"),
      least_natural: data.get("least_natural"),
      interact: data.get("interact"),
      reason: data.get("reason") || "",
      confirm_same: confirmSame,
    };
    if (root.dataset.policy === "block" && body.most_natural === body.least_natural) {
      warning.textContent = "The most natural and the least natural robot must be different.";
      warning.hidden = false;
      return;
    }
    setEnabled(false);
    status.textContent = "saving…";
    const result = await post(root.dataset.answerUrl, body);
    if (result.status === 200 || (result.status === 409 && result.data.kind === "conflict")) {
      status.textContent = "saved";
      window.location.assign(result.data.next);
      return;
    }
    setEnabled(true);
    status.textContent = "";
    warning.textContent = result.data.error;
    warning.hidden = false;
    if (result.status === 422) {
      confirmSame = true;
      document.getElementById("submit").textContent = "Yes, submit anyway";
    }
  });
})();
