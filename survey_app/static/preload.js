// Fetches a clip into the browser's cache ahead of its trial, so that its page plays it at once.
// The clip's URL is its assignment's own; the server credits the bytes it sends now toward that
// trial's watching once the trial's page is shown. A failed fetch costs nothing: the page loads it.
"use strict";
window.playableSource = function (player) {
  const sources = [...player.querySelectorAll("source")];
  return sources.find((source) => player.canPlayType(source.type)) || sources[0];
};
window.preloadClip = function (holder) {
  return fetch(window.playableSource(holder).src, {credentials: "same-origin"})
    .then((response) => response.arrayBuffer())
    .then(() => { holder.dataset.preloaded = "done"; })
    .catch(() => {});
};
(function () {
  const holder = document.getElementById("next-clip");
  if (holder && holder.dataset.preload === "now") window.preloadClip(holder);  // e.g. while reading the instructions
})();
