// Records the participant's display with their consent: viewport and screen (CSS px),
// devicePixelRatio and full-screen state. Without JavaScript the fields stay empty.
(function () {
  "use strict";
  var form = document.getElementById("consent-form");
  if (!form) { return; }
  function set(name, value) {
    var input = form.querySelector('input[name="' + name + '"]');
    if (input) { input.value = String(value); }
  }
  form.addEventListener("submit", function () {
    set("viewport_w", Math.round(window.innerWidth));
    set("viewport_h", Math.round(window.innerHeight));
    set("device_pixel_ratio", window.devicePixelRatio || 1);
    set("screen_w", Math.round(window.screen.width));
    set("screen_h", Math.round(window.screen.height));
    set("fullscreen", document.fullscreenElement ? "true" : "false");
  });
})();
