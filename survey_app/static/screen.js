// The screen check: post the window's size (a script file, so the page's CSP allows no inline script).
"use strict";
document.getElementById("width").value = window.innerWidth;
document.getElementById("height").value = window.innerHeight;
document.getElementById("screen-form").submit();
